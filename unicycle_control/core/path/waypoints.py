"""The points of a path: read from a file, checked, held to what their timing may cost.

Files: CSV with a header ``x,y`` (untimed) or ``t,x,y`` (timed), YAML rows
or mappings (:func:`read_waypoints`).

What a path may cost: :func:`check_waypoints` refuses, in one line and
before anything is allocated, points whose timing would not fit in bounded
time and memory, whether they come from a file or from the ``path`` topic:
more than MAX_POINTS points (a file: more than MAX_FILE_BYTES), a
coordinate beyond MAX_COORDINATE or a time beyond MAX_TIME, consecutive
points closer than MIN_STEP and, untimed, a polyline longer than MAX_GRID x
GRID_STEP (toppra's gridpoints) or one whose rounding would take more than
MAX_CURVE_SAMPLES samples (one per SPACING of line, BLEND_SAMPLES per
bending point). A run's reference covers at most margin x u_max x its
duration of the path; the bounds do not depend on the run, so a node with
no end (duration 0) is bounded too. The sampling of the curve (SPACING,
BLEND_SAMPLES) and of the timing (GRID_STEP, MIN_GRID) is defined here, with
the bounds it is counted against, and used by :mod:`.curve` and :mod:`.timing`.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path as FilePath

import numpy as np

#: Sample spacing of the rounded polyline before the spline fit [m].
SPACING = 0.02
#: Distance between toppra gridpoints [m] (at least MIN_GRID points per path).
GRID_STEP = 0.02
MIN_GRID = 50
#: Samples of a corner spiral (before the spline fit).
BLEND_SAMPLES = 801

# What a path may cost (module docstring): check_waypoints refuses more,
# before anything is allocated. The spline fit's memory and time grow with
# the samples of the rounded polyline, toppra's with its gridpoints.
#: Largest |x|, |y| of a point [m] (a local frame: coordinates resolve 1.2e-10 m, MIN_STEP / 1000).
MAX_COORDINATE = 1e6
#: Consecutive points closer than this [m] are the same point (the rounded
#: polyline's samples closer than 1e-9 m are merged: a curve needs room).
MIN_STEP = 1e-7
#: Largest |t| of a timed point [s].
MAX_TIME = 1e9
#: Most points of a path (a timed one: 10,000 points are 1,000 s at 10 Hz).
MAX_POINTS = 10_000
#: Largest waypoints file [bytes] (200 a point), refused before it is read.
MAX_FILE_BYTES = 200 * MAX_POINTS
#: Most samples of the rounded polyline of untimed points (one every SPACING
#: metres of line, BLEND_SAMPLES per bending point: about 1,200 bends).
MAX_CURVE_SAMPLES = 1_000_000
#: Most toppra gridpoints (GRID_STEP apart): untimed points at most
#: MAX_GRID x GRID_STEP = 500 m along, about 14 min at 0.8 x 0.75 m/s (a
#: default run, 200 s, drives at most 120 m of it).
MAX_GRID = 25_000


class PathError(ValueError):
    """Waypoints that cannot be followed (the message is one line)."""


def read_waypoints(file: str | FilePath) -> tuple[np.ndarray | None, np.ndarray]:
    """(t or None, xy) from a CSV or YAML file; raises PathError.

    CSV: a header line ``x,y`` or ``t,x,y`` (any column order, extra
    columns refused), then one point per line. YAML (``.yaml``/``.yml``): a
    list of ``[x, y]`` / ``[t, x, y]`` rows or of ``{x:, y:}`` / ``{t:, x:,
    y:}`` mappings, at the top level or under the key ``points``.
    """
    file = FilePath(file)
    try:
        size = file.stat().st_size
        if size > MAX_FILE_BYTES:
            raise PathError(f"{file}: {size:,} bytes, more than the {MAX_FILE_BYTES:,} of a waypoints file "
                            f"(at most {MAX_POINTS:,} points)")
        text = file.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise PathError(f"cannot read waypoints file {str(file)!r}: {getattr(exc, 'strerror', None) or exc}") from None
    if file.suffix.lower() in (".yaml", ".yml"):
        rows, columns = _yaml_rows(text, file)
    else:
        rows, columns = _csv_rows(text, file)
    if len(rows) > MAX_POINTS:
        raise PathError(f"{file}: {len(rows):,} points, more than {MAX_POINTS:,}")
    try:
        table = np.array(rows, dtype=float).reshape(len(rows), len(columns))
    except (TypeError, ValueError):
        raise PathError(f"{file}: every point must hold the numbers {', '.join(columns)}") from None
    t = table[:, columns.index("t")] if "t" in columns else None
    xy = np.column_stack([table[:, columns.index("x")], table[:, columns.index("y")]])
    check_waypoints(xy, t, where=str(file))
    return t, xy


def _csv_rows(text: str, file: FilePath) -> tuple[list[list[str]], list[str]]:
    lines = [row for row in csv.reader(text.splitlines()) if row and any(c.strip() for c in row)]
    if not lines:
        raise PathError(f"{file}: empty waypoints file (expected a header x,y or t,x,y)")
    columns = [c.strip().lower() for c in lines[0]]
    if sorted(columns) not in (["x", "y"], ["t", "x", "y"]):
        raise PathError(f"{file}: header must be x,y or t,x,y, got {','.join(lines[0])!r}")
    rows = lines[1:]
    for i, row in enumerate(rows, start=2):
        if len(row) != len(columns):
            raise PathError(f"{file}: line {i} has {len(row)} values, expected {len(columns)}")
    return rows, columns


def _yaml_rows(text: str, file: FilePath) -> tuple[list, list[str]]:
    import yaml

    try:  # libyaml's parser where PyYAML has it: the same values, about four times faster
        data = yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except yaml.YAMLError as exc:
        raise PathError(f"{file}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if isinstance(data, dict):
        data = data.get("points")
    if not isinstance(data, list) or not data:
        raise PathError(f"{file}: expected a list of points (or a mapping with 'points')")
    if all(isinstance(p, dict) for p in data):
        columns = ["t", "x", "y"] if all("t" in p for p in data) else ["x", "y"]
        if any(set(p) - {"t", "x", "y"} or not {"x", "y"} <= set(p) for p in data):
            raise PathError(f"{file}: every point needs x and y (and optionally t), nothing else")
        return [[p[c] for c in columns] for p in data], columns
    lengths = {len(p) if isinstance(p, list) else -1 for p in data}
    if lengths == {2}:
        return data, ["x", "y"]
    if lengths == {3}:
        return data, ["t", "x", "y"]
    raise PathError(f"{file}: every point must be [x, y] or every point [t, x, y]")


def check_waypoints(xy: np.ndarray, t: np.ndarray | None = None, where: str = "path") -> None:
    """Raise PathError unless the points can be followed: at least two and at
    most MAX_POINTS, finite and within MAX_COORDINATE of the origin, no two
    consecutive ones within MIN_STEP, times (if any) increasing and within MAX_TIME;
    untimed ones within what their timing may cost (:func:`check_cost`)."""
    xy = np.asarray(xy, dtype=float)
    if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) < 2:
        raise PathError(f"{where}: need at least two points, got {len(xy)}")
    if len(xy) > MAX_POINTS:
        raise PathError(f"{where}: {len(xy):,} points, more than {MAX_POINTS:,}")
    bad = ~np.isfinite(xy).all(axis=1) | (~np.isfinite(t) if t is not None else False)
    if bad.any():
        raise PathError(f"{where}: point {int(np.argmax(bad)) + 1} is not a finite number (NaN or inf)")
    far = (np.abs(xy) > MAX_COORDINATE).any(axis=1)
    if far.any():
        i = int(np.argmax(far))
        raise PathError(f"{where}: point {i + 1} ({xy[i, 0]:g}, {xy[i, 1]:g}) is beyond {MAX_COORDINATE:g} m "
                        "of the origin (use a local frame)")
    if t is not None and (np.abs(t) > MAX_TIME).any():
        i = int(np.argmax(np.abs(t) > MAX_TIME))
        raise PathError(f"{where}: point {i + 1} has t = {t[i]:g}, beyond {MAX_TIME:g} s")
    steps = np.hypot(*np.diff(xy, axis=0).T)
    if (steps < MIN_STEP).any():
        i = int(np.argmax(steps < MIN_STEP))
        raise PathError(f"{where}: points {i + 1} and {i + 2} are the same point ({xy[i, 0]:g}, {xy[i, 1]:g}; "
                        f"closer than {MIN_STEP:g} m)")
    if t is not None and not (np.diff(t) > 0.0).all():
        i = int(np.argmax(np.diff(t) <= 0.0))
        raise PathError(f"{where}: times must increase, point {i + 2} has t = {t[i + 1]:g} after {t[i]:g}")
    if t is None:
        check_cost(xy, steps, where)


def check_cost(xy: np.ndarray, steps: np.ndarray, where: str = "path") -> None:
    """Raise PathError when timing the untimed points ``xy`` (finite, within
    MAX_COORDINATE; ``steps`` [m] the lengths of their segments) would take
    more than MAX_GRID toppra gridpoints (a polyline longer than MAX_GRID x
    GRID_STEP metres; the rounded curve is no longer) or MAX_CURVE_SAMPLES
    samples of the rounded polyline (at most ceil(step / SPACING) + 1 per
    segment and BLEND_SAMPLES per bending point; :func:`round_corners`)."""
    length = float(steps.sum())
    if length > MAX_GRID * GRID_STEP:
        raise PathError(f"{where}: {length:,.1f} m long, more than the {MAX_GRID * GRID_STEP:,.0f} m that can be timed "
                        f"({MAX_GRID:,} gridpoints {GRID_STEP:g} m apart; split the path)")
    bends, samples = rounding_samples(xy, steps)
    if samples > MAX_CURVE_SAMPLES:
        raise PathError(f"{where}: {bends:,} bending points make {samples:,} samples of the rounded polyline, more "
                        f"than {MAX_CURVE_SAMPLES:,} ({BLEND_SAMPLES} a bend, one per {SPACING:g} m; thin the points)")


def rounding_samples(xy: np.ndarray, steps: np.ndarray) -> tuple[int, int]:
    """(bending points, samples): how many points of ``xy`` :func:`round_corners`
    rounds (every turn over 1e-6 rad, none missed) and at most how many
    samples its polyline takes (``steps`` [m] the segments' lengths)."""
    seg = np.diff(xy, axis=0) / steps[:, None]
    bends = int(((seg[:-1] * seg[1:]).sum(axis=1) < math.cos(0.999e-6)).sum())
    return bends, 1 + int(np.ceil(steps / SPACING).sum()) + len(steps) + BLEND_SAMPLES * bends
