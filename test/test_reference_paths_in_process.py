"""reference_trajectory's path sources in process (a node in its own
Context, parameters set and messages handed to it directly, no spinning):
a bad waypoints file set at runtime is refused and the old path kept; a
path in another frame, with NaN, with one pose or beyond what its timing
may cost stops the reference."""
from __future__ import annotations

import math
from pathlib import Path

import pytest

pytest.importorskip("rclpy", reason="the node tests need rclpy")

from geometry_msgs.msg import PoseStamped  # noqa: E402
from nav_msgs.msg import Path as PathMsg  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from unicycle_control.core.path.waypoints import MAX_POINTS  # noqa: E402
from unicycle_control.nodes.reference_trajectory import ReferenceTrajectory  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def make(make_node):
    """``make(**parameters)``: a reference_trajectory node in the test's own Context."""
    return lambda **overrides: make_node(ReferenceTrajectory, **overrides)


def path_msg(points, frame="odom") -> PathMsg:
    msg = PathMsg()
    msg.header.frame_id = frame
    for x, y in points:
        pose = PoseStamped()
        pose.pose.position.x, pose.pose.position.y = float(x), float(y)
        msg.poses.append(pose)
    return msg


def test_a_bad_waypoints_file_set_at_runtime_is_refused_and_the_old_path_kept(make, tmp_path):
    node = make(trajectory="waypoints", waypoints=str(ROOT / "config" / "paths" / "hairpin.csv"))
    path = node._traj.path
    bad = tmp_path / "dup.csv"
    bad.write_text("x,y\n0,0\n1,1\n1,1\n")
    result = node.set_parameters([Parameter("waypoints", value=str(bad))])[0]
    assert not result.successful and "points 2 and 3 are the same point" in result.reason
    assert node._traj.path is path and node.get_parameter("waypoints").value.endswith("hairpin.csv")
    far = tmp_path / "far.csv"
    far.write_text("x,y\n0.2,0.0\n1e5,0.0\n")
    result = node.set_parameters([Parameter("waypoints", value=str(far))])[0]
    assert not result.successful and "more than the 500 m that can be timed" in result.reason, result.reason
    assert node._traj.path is path
    good = node.set_parameters([Parameter("waypoints", value=str(ROOT / "config" / "paths" / "lawn_mower.yaml"))])[0]
    assert good.successful and node._traj.path is not path


@pytest.mark.parametrize("points, frame, words", [
    ([(0.0, 0.0), (1.0, 0.0)], "map", "path in frame 'map'"),
    ([(0.0, 0.0), (math.nan, 1.0)], "odom", "not a finite number"),
    ([(2.0, 0.0)], "odom", "need at least two points"),
    ([(1.0, 0.0), (1.0, 0.0), (2.0, 0.0)], "odom", "are the same point"),
    ([(0.2, 0.0), (1e308, 1e308)], "odom", "point 2 (1e+308, 1e+308) is beyond 1e+06 m of the origin"),
    ([(0.2, 0.0), (1e5, 0.0)], "odom", "99,999.8 m long, more than the 500 m that can be timed"),
    ([(0.01 * i, 0.0) for i in range(MAX_POINTS + 1)], "odom", f"{MAX_POINTS + 1:,} poses, more than {MAX_POINTS:,}"),
])
def test_a_path_that_cannot_be_followed_stops_the_reference_with_one_line(make, points, frame, words):
    node = make(trajectory="path")
    node._on_path(path_msg([(0.0, 0.0), (3.0, 0.0)]))
    assert node._paths.sample(1.0) is not None, "a good path is followed"
    errors = []
    logger = node.get_logger()
    node.get_logger = lambda: type("Log", (), {"error": staticmethod(errors.append), "info": logger.info})()
    node._on_path(path_msg(points, frame))
    assert node._paths.sample(1.0) is None, f"{words}: no reference after it"
    assert len(errors) == 1 and words in errors[0] and "\n" not in errors[0], errors
    node._on_path(path_msg([(0.0, 0.0), (0.0, 2.0)]))
    assert node._paths.sample(1.0) is not None, "the next good path is followed again"
