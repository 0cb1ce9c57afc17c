"""A still of the Foxglove layout (config/foxglove/unicycle_view.json) drawn
from a bag with the view topics (``unicycle-run --view``), with our own
plotting: the top view in the odom frame (the reference path, the stretch
ahead, the trails of h, the footprints every ``every`` seconds, h and h_d at
the end) beside the layout's plots (the distance error, u and w against
their commands and limits, theta_hat).

    python -m unicycle_control.analysis.view_figure BAG OUT.png [--every S]
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from ..core.geometry import quaternion_to_yaw

VIEW = ("/view/markers", "/view/reference_ahead", "/view/trail_truth", "/view/trail_odom", "/view/error",
        "/view/limits", "/reference_path", "/ground_truth", "/cmd_vel", "/cmd_vel_desired", "/theta_hat")


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


#: Of these only the last message is drawn (each holds the whole path or trail): the others are not decoded.
LAST_ONLY = ("/view/reference_ahead", "/view/trail_truth", "/view/trail_odom", "/reference_path")


def read_view(bag: Path) -> dict[str, list]:
    """topic -> [(log time [s], decoded message)] of :data:`VIEW`, in bag
    order (rosbags); of :data:`LAST_ONLY` the last message alone."""
    from rosbags.highlevel import AnyReader

    out: dict[str, list] = {t: [] for t in VIEW}
    with AnyReader([Path(bag)]) as reader:
        conns = [c for c in reader.connections if c.topic in out]
        last = {}
        for conn, t, raw in reader.messages(connections=conns):
            if conn.topic in LAST_ONLY:
                last[conn.topic] = (t, raw, conn.msgtype)
            else:
                out[conn.topic].append((t * 1e-9, reader.deserialize(raw, conn.msgtype)))
        for topic, (t, raw, msgtype) in last.items():
            out[topic].append((t * 1e-9, reader.deserialize(raw, msgtype)))
    return out


def _xy(path_msg) -> np.ndarray:
    return np.array([(p.pose.position.x, p.pose.position.y) for p in path_msg.poses]).reshape(-1, 2)


def _placed(marker) -> np.ndarray:
    """The marker's points in the odom frame (its pose applied)."""
    o, p = marker.pose.orientation, marker.pose.position
    psi = quaternion_to_yaw(o.x, o.y, o.z, o.w)
    c, s = math.cos(psi), math.sin(psi)
    pts = np.array([(q.x, q.y) for q in marker.points])
    return np.column_stack([p.x + c * pts[:, 0] - s * pts[:, 1], p.y + s * pts[:, 0] + c * pts[:, 1]])


def plot_view(bag: Path, out: Path, every: float = 20.0) -> Path:
    from ..extras import pyplot

    plt = pyplot()
    data = read_view(bag)
    if not data["/view/markers"]:
        raise ValueError(f"{bag} has no view topics: record it with unicycle-run --view")
    fig = plt.figure(figsize=(13, 7))
    grid = fig.add_gridspec(4, 2, width_ratios=(3, 2))
    top = fig.add_subplot(grid[:, 0])
    if data["/reference_path"]:
        xy = _xy(data["/reference_path"][-1][1])
        top.plot(xy[:, 0], xy[:, 1], color="#888888", lw=1, label="reference_path")
    for topic, colour, label in (("/view/trail_truth", "#1f77b4", "trail of h (true)"),
                                 ("/view/trail_odom", "#ff7f0e", "trail of h (odometry)"),
                                 ("/view/reference_ahead", "#d62728", "reference ahead")):
        xy = _xy(data[topic][-1][1])
        top.plot(xy[:, 0], xy[:, 1], color=colour, lw=2 if "ahead" in topic else 1.2, label=label)
    next_t = 0.0
    for _, msg in data["/view/markers"]:
        t = _stamp(msg.markers[0])
        if t + 1e-9 >= next_t or msg is data["/view/markers"][-1][1]:
            xy = _placed(msg.markers[0])
            top.plot(xy[:, 0], xy[:, 1], color="#1f77b4", lw=0.8, alpha=0.6)
            next_t = t + every
    last = data["/view/markers"][-1][1].markers
    top.plot(last[2].pose.position.x, last[2].pose.position.y, "o", color="#1f77b4", label="h")
    top.plot(last[3].pose.position.x, last[3].pose.position.y, "o", color="#d62728", label="h_d")
    top.set_aspect("equal")
    top.set_xlabel("x [m] (odom)")
    top.set_ylabel("y [m]")
    top.set_title(f"footprints every {every:g} s, trails, the path ahead")
    top.legend(loc="upper right", fontsize=8)

    def series(topic, get, stamp=True):
        rows = [(_stamp(m) if stamp else t, get(m)) for t, m in data[topic]]
        return np.array(rows).reshape(-1, 2) if rows else np.zeros((0, 2))

    ax = fig.add_subplot(grid[0, 1])
    e = series("/view/error", lambda m: m.vector.z)
    ax.plot(e[:, 0], e[:, 1], color="#d62728")
    ax.set_ylabel("|h_d - h| [m]")
    for row, (field, name, unit) in enumerate((("x", "u", "m/s"), ("z", "w", "rad/s")), start=1):
        ax = fig.add_subplot(grid[row, 1], sharex=fig.axes[1])
        lin = field == "x"
        pick = (lambda tw: tw.linear.x) if lin else (lambda tw: tw.angular.z)
        for topic, get, colour, style, label in (
                ("/ground_truth", lambda m: pick(m.twist.twist), "#1f77b4", "-", f"{name} (true)"),
                ("/cmd_vel", lambda m: pick(m.twist), "#ff7f0e", "-", f"{name} command"),
                ("/cmd_vel_desired", lambda m: pick(m.twist), "#2ca02c", "--", f"{name} desired")):
            s = series(topic, get)
            if len(s):
                ax.plot(s[:, 0], s[:, 1], style, color=colour, lw=1, label=label)
        lim = series("/view/limits", lambda m: pick(m.twist))
        ax.plot(lim[:, 0], lim[:, 1], "--", color="#d62728", lw=1, label="limits")
        ax.plot(lim[:, 0], -lim[:, 1], "--", color="#d62728", lw=1)
        ax.set_ylabel(f"{name} [{unit}]")
        ax.legend(loc="upper right", fontsize=7, ncol=2)
    ax = fig.add_subplot(grid[3, 1], sharex=fig.axes[1])
    theta = data["/theta_hat"]
    if theta:  # no header: one per step, right after the step's cmd_vel, so at the commands' stamps
        values = np.array([list(m.data) for _, m in theta])
        stamps = [_stamp(m) for _, m in data["/cmd_vel"]]
        n = min(len(stamps), len(values))
        times, values = np.array(stamps[:n]), values[:n]
        for i in range(values.shape[1]):
            ax.plot(times, values[:, i], lw=1, label=f"theta_hat_{i + 1}")
        ax.legend(loc="upper right", fontsize=7, ncol=3)
    ax.set_ylabel("theta_hat")
    ax.set_xlabel("t [s]")
    fig.suptitle("the view of a run, drawn from its bag as config/foxglove/unicycle_view.json lays it out")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="view_figure", description=__doc__.split("\n\n")[0])
    parser.add_argument("bag")
    parser.add_argument("out")
    parser.add_argument("--every", type=float, default=20.0, help="seconds between the footprints drawn")
    args = parser.parse_args(argv)
    print(plot_view(Path(args.bag), Path(args.out), args.every))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
