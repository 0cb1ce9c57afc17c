"""The paper's figures (Fig. 3-8 equivalents) from a run's time series.

``series`` maps names to arrays of one row per control step: ``t``, ``x``,
``y`` (true position of h), ``xd``, ``yd``, ``d``, ``u``, ``w``, ``ud``,
``wd`` and, for Case III, ``theta_hat`` (N x 6). Figures are written with
the non-interactive Agg backend.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from ..extras import pyplot

CSV_COLUMNS = ("t", "x", "y", "psi", "u", "w", "xd", "yd", "ud", "wd", "u_ref", "w_ref", "d")


def _pyplot():
    return pyplot()


def write_csv(series: Mapping[str, np.ndarray], path: Path) -> Path:
    cols = [c for c in CSV_COLUMNS if c in series]
    table = np.column_stack([series[c] for c in cols])
    header = ",".join(cols)
    if "theta_hat" in series:
        table = np.column_stack([table, series["theta_hat"]])
        header += "," + ",".join(f"theta_hat{i + 1}" for i in range(6))
    np.savetxt(path, table, delimiter=",", header=header, comments="", fmt="%.10g")
    return path


def _mark_adaptation(ax, adapt_start: float | None, t_end: float) -> None:
    if adapt_start is not None and 0.0 < adapt_start < t_end:
        ax.axvline(adapt_start, color="0.5", ls=":", lw=1, label="adaptation on")


def _desired_and_actual(plt, series: Mapping[str, np.ndarray], rows, title: str):
    """A figure of one panel per (key, unit, desired label, actual label) of
    ``rows``: series[key + "d"] dashed, series[key] solid, against t."""
    fig, axes = plt.subplots(len(rows), 1, figsize=(7, 5), sharex=True)
    for ax, (key, unit, desired, actual) in zip(axes, rows):
        ax.plot(series["t"], series[key + "d"], "k--", lw=1, label=desired.format(key))
        ax.plot(series["t"], series[key], lw=1, label=actual.format(key))
        ax.set_ylabel(f"{key} [{unit}]")
        ax.legend(fontsize=8, loc="upper right")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title(title)
    return fig


def plot_run(series: Mapping[str, np.ndarray], out: Path, *, title: str, adapt_start: float | None = None,
             with_theta: bool = False) -> list[Path]:
    """Write the figures of one run into ``out``; return their paths."""
    plt = _pyplot()
    out.mkdir(parents=True, exist_ok=True)
    t = series["t"]
    written: list[Path] = []

    def save(fig, name: str) -> None:
        fig.suptitle(title, fontsize=10)
        fig.tight_layout()
        path = out / name
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    fig, ax = plt.subplots(figsize=(6, 5))
    ax.plot(series["xd"], series["yd"], "k--", lw=1, label="reference")
    if adapt_start is not None and with_theta:
        before = t < adapt_start
        ax.plot(series["x"][before], series["y"][before], color="tab:red", lw=1, label="robot, before adaptation")
        ax.plot(series["x"][~before], series["y"][~before], color="tab:blue", lw=1, label="robot, after adaptation")
    else:
        ax.plot(series["x"], series["y"], color="tab:blue", lw=1, label="robot (point h)")
    ax.plot(series["x"][:1], series["y"][:1], "o", color="tab:green", label="start")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=8, loc="best")
    ax.set_title("path tracking")
    save(fig, "path.png")

    fig, axes = plt.subplots(2, 1, figsize=(6, 7), gridspec_kw={"height_ratios": (3, 1)})
    _error_along_path(axes, series)
    save(fig, "path_error.png")

    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(t, series["d"], lw=1)
    _mark_adaptation(ax, adapt_start if with_theta else None, float(t[-1]) if len(t) else 0.0)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance error |hd - h| [m]")
    ax.set_title("distance error")
    ax.grid(alpha=0.3)
    save(fig, "distance_error.png")

    save(_desired_and_actual(plt, series, (("x", "m", "{}d", "{}"), ("y", "m", "{}d", "{}")), "position tracking"),
         "xy_tracking.png")
    save(_desired_and_actual(plt, series, (("u", "m/s", "{}d (kinematic controller)", "{} (robot)"),
                                           ("w", "rad/s", "{}d (kinematic controller)", "{} (robot)")),
                             "velocity tracking"), "velocities.png")

    if with_theta and "theta_hat" in series:
        th = np.asarray(series["theta_hat"])
        fig, axes = plt.subplots(3, 2, figsize=(8, 6), sharex=True)
        for i, ax in enumerate(axes.flat):
            ax.plot(t, th[:, i], lw=1)
            ax.set_ylabel(f"theta_hat{i + 1}")
            _mark_adaptation(ax, adapt_start, float(t[-1]) if len(t) else 0.0)
            ax.grid(alpha=0.3)
        for ax in axes[-1]:
            ax.set_xlabel("t [s]")
        save(fig, "parameters.png")
    return written


def _error_along_path(axes, series: Mapping[str, np.ndarray]) -> None:
    """The reference path coloured by the distance error d, the robot's h
    over it, and d against the distance s along the reference [m]."""
    from matplotlib.collections import LineCollection

    xd, yd, d = (np.asarray(series[k], dtype=float) for k in ("xd", "yd", "d"))
    ax, ax_s = axes
    pts = np.column_stack([xd, yd])
    segments = np.stack([pts[:-1], pts[1:]], axis=1)
    lines = LineCollection(segments, array=0.5 * (d[:-1] + d[1:]), cmap="viridis", lw=3)
    ax.add_collection(lines)
    ax.plot(series["x"], series["y"], color="k", lw=0.6, label="robot (point h)")
    ax.plot(xd[:1], yd[:1], "o", color="tab:green", label="start")
    ax.figure.colorbar(lines, ax=ax, label="distance error d [m]")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.legend(fontsize=8, loc="best")
    ax.set_title("error along the path")
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(xd), np.diff(yd)))])
    ax_s.plot(s, d, lw=1)
    ax_s.set_xlabel("distance along the reference s [m]")
    ax_s.set_ylabel("d [m]")
    ax_s.grid(alpha=0.3)


def write_outputs(series: Mapping[str, np.ndarray], out: Path, *, case: int, adapt_start: float | None) -> list[Path]:
    """CSV of the series plus the figures of :func:`plot_run`."""
    out.mkdir(parents=True, exist_ok=True)
    written = [write_csv(series, out / "series.csv")]
    written += plot_run(series, out, title=f"Case {'I' * case if case < 4 else case}", adapt_start=adapt_start,
                        with_theta=case == 3)
    return written


def plot_overlay(runs: Sequence[tuple[str, Mapping[str, np.ndarray]]], out: Path) -> list[Path]:
    """Overlay of several runs: distance error and path, one line per run."""
    plt = _pyplot()
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for label, s in runs:
        ax.plot(s["t"], s["d"], lw=1, label=label)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance error [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    p1 = out / "compare_distance_error.png"
    fig.savefig(p1, dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 5))
    if runs:
        ax.plot(runs[0][1]["xd"], runs[0][1]["yd"], "k--", lw=1, label="reference")
    for label, s in runs:
        ax.plot(s["x"], s["y"], lw=1, label=label)
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=8)
    fig.tight_layout()
    p2 = out / "compare_path.png"
    fig.savefig(p2, dpi=110)
    plt.close(fig)
    return [p1, p2]
