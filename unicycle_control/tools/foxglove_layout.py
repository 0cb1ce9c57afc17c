"""The Foxglove layout of the repo, ``config/foxglove/unicycle_view.json``,
made with the Foxglove SDK's layout classes (``foxglove.layouts``, the
[view] extra): ``python -m unicycle_control.tools.foxglove_layout [OUT]``.
A test holds the file equal to what this module renders, and every topic
and message path it names present in a recorded bag.

Left a 3D panel in the odom frame: the reference path and the stretch
ahead, the trails of h (true, measured), the footprints, h and h_d, the
odometry's pose. Right, plots against the header stamps (in lockstep the
simulated time): the distance error, u and w against their commands (and
the desired velocities of Case III) and limits, the six estimates
theta_hat.
"""
from __future__ import annotations

import sys
from pathlib import Path

LAYOUT = Path(__file__).resolve().parents[2] / "config" / "foxglove" / "unicycle_view.json"
FRAME = "odom"


def _series(value: str, label: str, color: str, *, dashed: bool = False, header: bool = True):
    import foxglove.layouts as fl

    return fl.PlotSeries(value=value, label=label, color=color, enabled=True,
                         timestamp_method="headerStamp" if header else "receiveTime",
                         line_style="dashed" if dashed else None)


def _plot(title: str, series, y_label: str | None = None):
    import foxglove.layouts as fl

    return fl.PlotPanel(title=title, config=fl.PlotConfig(paths=series, show_legend=True, legend_display="top",
                                                           show_x_axis_labels=True, show_y_axis_labels=True,
                                                           is_synced=True, x_axis_val="timestamp"))


def velocity_plot(name: str, field: str, unit: str):
    """u (``field`` linear.x) or w (angular.z): measured, commanded, desired, the limit and its negative."""
    return _plot(f"{name} [{unit}]", [
        _series(f"/ground_truth.twist.twist.{field}", f"{name} (true)", "#1f77b4"),
        _series(f"/cmd_vel.twist.{field}", f"{name} command", "#ff7f0e"),
        _series(f"/cmd_vel_desired.twist.{field}", f"{name} desired (eq. 7)", "#2ca02c", dashed=True),
        _series(f"/view/limits.twist.{field}", f"{name} limit", "#d62728", dashed=True),
        _series(f"/view/limits.twist.{field}.@negative", f"-{name} limit", "#d62728", dashed=True),
    ])


def build():
    """The layout (a ``foxglove.layouts.Layout``)."""
    import foxglove.layouts as fl

    lines = {"/reference_path": ("#888888", 0.01), "/view/reference_ahead": ("#d62728", 0.03),
             "/view/trail_truth": ("#1f77b4", 0.02), "/view/trail_odom": ("#ff7f0e", 0.015)}
    topics = {topic: fl.BaseRendererPosesTopicSettings(visible=True, type="line", line_width=width,
                                                       gradient=(color, color))
              for topic, (color, width) in lines.items()}
    topics["/view/markers"] = fl.BaseRendererRosMarkerTopicSettings(visible=True)
    topics["/odom"] = fl.BaseRendererPoseTopicSettings(visible=True, type="arrow", color="#ff7f0e")
    three_d = fl.ThreeDeePanel(title="robot, h and the paths (odom frame)", config=fl.ThreeDeeConfig(
        follow_tf=FRAME, fixed_frame=FRAME, follow_mode="follow-none", topics=topics,
        layers={"grid": fl.BaseRendererGridLayerSettings(visible=True, frame_id=FRAME, size=10, divisions=20)},
        camera_state=fl.ThreeDeeCameraState(perspective=False, distance=6.0, phi=0.0, target=(0.0, 0.0, 0.0))))
    theta = _plot("theta_hat", [_series(f"/theta_hat.data[{i}]", f"theta_hat_{i + 1}", color, header=False)
                                for i, color in enumerate(("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
                                                           "#8c564b"))])
    error = _plot("distance error |h_d - h| [m]", [_series("/view/error.vector.z", "|h_d - h|", "#d62728")])
    plots = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=error), fl.SplitItem(content=velocity_plot("u", "linear.x", "m/s")),
        fl.SplitItem(content=velocity_plot("w", "angular.z", "rad/s")), fl.SplitItem(content=theta)])
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=three_d), fl.SplitItem(proportion=2, content=plots)]))


def render() -> str:
    """The layout file's text: the SDK's JSON, indented, one newline at the end."""
    import json

    return json.dumps(json.loads(build().to_json()), indent=2) + "\n"


def main(argv: list[str] | None = None) -> int:
    from ..extras import require

    require("foxglove")
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else LAYOUT
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(render())
    print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
