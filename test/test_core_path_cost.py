"""What a path may cost (core/path/waypoints.py, check_waypoints): points that cannot
be timed within the bounds are refused in one line (PathError) before
anything is allocated, from a file and from the topic's PathReference alike;
everything else is timed. Hypothesis over coordinates and counts, the
bounds scaled down so that a path at the bound times in a moment."""
from __future__ import annotations

import math
import re
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st

from graphutil import run_tool
from unicycle_control.core.path import waypoints as P
from unicycle_control.core.path.curve import round_corners
from unicycle_control.core.path.reference import PathReference
from unicycle_control.core.path.timing import PathSettings, load_path, plan
from unicycle_control.core.path.waypoints import PathError, read_waypoints

ROOT = Path(__file__).resolve().parents[1]
SETTINGS = PathSettings()
#: The bounds of the property tests: small enough that timing a path at them takes a moment.
SMALL = {"MAX_POINTS": 60, "MAX_CURVE_SAMPLES": 20_000, "MAX_GRID": 400}
#: What timing may allocate at SMALL's bounds [bytes]: 240 B a sample and 1 kB a gridpoint
#: (module constants' comment), twice over, and 2 MB for toppra's and scipy's fixed costs.
PEAK = 2 * (240 * SMALL["MAX_CURVE_SAMPLES"] + 1024 * SMALL["MAX_GRID"]) + 2_000_000

# Coordinates of every magnitude: a path of some size somewhere (mostly paths that
# time), sometimes with one point anywhere, non-finite or at the bound.
unit = st.floats(min_value=-1.0, max_value=1.0)
anywhere = st.floats(allow_nan=False, allow_infinity=False)
odd = st.one_of(anywhere, st.sampled_from([math.nan, math.inf, -math.inf, P.MAX_COORDINATE, -P.MAX_COORDINATE,
                                           math.nextafter(P.MAX_COORDINATE, math.inf)]))


@st.composite
def points(draw) -> list[tuple[float, float]]:
    size = draw(st.sampled_from([1e-6, 1e-3, 0.3, 1.0, 3.0, 1e3]))  # [m]
    origin = draw(st.sampled_from([0.0, 1e3, P.MAX_COORDINATE - 10.0]))
    count = draw(st.integers(0, 10))
    xy = [(origin + size * x, origin + size * y) for x, y in draw(st.lists(st.tuples(unit, unit), min_size=count,
                                                                            max_size=count))]
    if draw(st.integers(0, 3)) == 0:
        xy.insert(draw(st.integers(0, len(xy))), draw(st.tuples(odd, st.one_of(odd, unit))))
    return xy


@pytest.fixture(scope="module")
def imported():
    """scipy and toppra imported (their import is no cost of a path)."""
    plan(None, np.array([[0.0, 0.0], [1.0, 0.0]]), SETTINGS)


@pytest.fixture
def small_bounds(monkeypatch, imported):
    for name, value in SMALL.items():
        monkeypatch.setattr(P, name, value)


def write(tmp_path, name, text):
    f = tmp_path / name
    f.write_text(text)
    return f


def one_line_refusal(exc: PathError) -> str:
    text = str(exc)
    assert text and "\n" not in text, repr(text)
    return text


def timed_or_refused(t, xy) -> str | None:
    """Time the points: None when they time (a finite reference at both ends), else the one-line refusal."""
    tracemalloc.start()
    try:
        path = plan(t, xy, SETTINGS)
    except PathError as exc:
        event("refused: " + re.sub(r"[-0-9.e+,()]+", "#", str(exc))[:70])
        return one_line_refusal(exc)
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    assert peak < PEAK, f"{peak / 1e6:.1f} MB"
    event("timed")
    assert math.isfinite(path.duration) and path.duration >= 0.0
    for tau in (0.0, path.duration):
        assert all(math.isfinite(v) for v in path.sample(tau)), tau
    return None


# --- files as a user writes them ---------------------------------------------------------

@pytest.mark.parametrize("far, words", [
    ("1e308,1e308", "point 2 (1e+308, 1e+308) is beyond 1e+06 m of the origin"),
    ("1e9,0.0", "point 2 (1e+09, 0) is beyond 1e+06 m of the origin"),
    ("1e5,0.0", "99,999.8 m long, more than the 500 m that can be timed (25,000 gridpoints"),
])
def test_a_point_too_far_to_time_is_refused_in_one_line_before_the_curve_is_made(tmp_path, far, words):
    file = write(tmp_path, "far.csv", f"x,y\n0.2,0.0\n{far}\n")
    with pytest.raises(PathError) as info:
        read_waypoints(file)
    assert one_line_refusal(info.value).startswith(f"{file}: {words}")


def test_unicycle_sim_refuses_a_path_too_long_to_time_in_one_line_with_status_2(tmp_path):
    file = write(tmp_path, "far.csv", "x,y\n0.2,0.0\n1e5,0.0\n")
    out = run_tool("tools.simulate", "--case", "1", "--waypoints", file, "--json", timeout=120)
    assert out.returncode == 2 and out.stdout == "", out.stderr
    assert out.stderr == f"unicycle-sim: error: {file}: 99,999.8 m long, more than the 500 m that can be timed " \
                         "(25,000 gridpoints 0.02 m apart; split the path)\n"


def test_a_file_larger_than_its_points_may_be_is_refused_unread(tmp_path):
    file = write(tmp_path, "big.csv", "x,y\n" + "#" * P.MAX_FILE_BYTES)
    with pytest.raises(PathError, match=f"more than the {P.MAX_FILE_BYTES:,} of a waypoints file"):
        read_waypoints(file)


def test_more_points_than_the_bound_are_refused_and_the_bound_itself_is_read(tmp_path):
    rows = "".join(f"{0.01 * i:.2f},0\n" for i in range(P.MAX_POINTS))
    assert len(read_waypoints(write(tmp_path, "ok.csv", "x,y\n" + rows))[1]) == P.MAX_POINTS
    with pytest.raises(PathError, match=f"{P.MAX_POINTS + 1:,} points, more than {P.MAX_POINTS:,}"):
        read_waypoints(write(tmp_path, "more.csv", "x,y\n" + rows + "200,0\n"))


def test_a_path_at_the_length_bound_is_accepted_and_just_beyond_it_refused():
    length = P.MAX_GRID * P.GRID_STEP
    P.check_waypoints(np.array([[0.0, 0.0], [length, 0.0]]))
    with pytest.raises(PathError, match="m that can be timed"):
        P.check_waypoints(np.array([[0.0, 0.0], [length + 0.1, 0.0]]))


def test_bending_points_beyond_the_sample_bound_are_refused_naming_it():
    bends = P.MAX_CURVE_SAMPLES // P.BLEND_SAMPLES + 1
    zigzag = np.array([[0.05 * i, 0.05 * (i % 2)] for i in range(bends + 2)])
    with pytest.raises(PathError, match=f"{bends:,} bending points make .* samples of the rounded polyline, more than "
                                        f"{P.MAX_CURVE_SAMPLES:,}"):
        P.check_waypoints(zigzag)


def test_the_sample_estimate_is_never_below_what_the_curve_takes():
    """check_cost's count bounds round_corners' samples (one spline coefficient each) from above."""
    rng = np.random.default_rng(0)
    examples = [read_waypoints(f)[1] for f in sorted((ROOT / "config" / "paths").glob("*"))]
    polylines = [np.cumsum(rng.uniform(-1.0, 1.0, (int(rng.integers(2, 12)), 2)), axis=0) for _ in range(20)]
    checked = 0
    for xy in examples + polylines:
        _, estimate = P.rounding_samples(xy, np.hypot(*np.diff(xy, axis=0).T))
        try:
            curve = round_corners(xy, SETTINGS.tolerance)
        except PathError as exc:
            assert "turns back on itself" in str(exc)
            continue
        assert len(curve.spline.t) - curve.spline.k - 1 <= estimate
        checked += 1
    assert checked >= len(examples) + 10


# --- every input: timed or refused in one line -------------------------------------------

@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(points(), st.booleans(), st.lists(st.floats(min_value=1e-3, max_value=10.0), min_size=12, max_size=12),
       st.sampled_from([1.0, 1.0, 1.0, 1e8, 1e12]))
@example([(0.2, 0.0), (1e308, 1e308)], False, [1.0] * 12, 1.0)
@example([(0.2, 0.0), (1e9, 0.0)], False, [1.0] * 12, 1.0)
@example([(0.2, 0.0), (1e5, 0.0)], False, [1.0] * 12, 1.0)
@example([(-1.7976931348623157e308, 0.0), (1.7976931348623157e308, 0.0)], False, [1.0] * 12, 1.0)
@example([(0.0, 0.0), (1e-9, 0.0), (1e-9, 1e-9)], False, [1.0] * 12, 1.0)  # the same point
@example([(0.0, 0.0), (2e-7, 0.0), (2e-7, 2e-7)], False, [1.0] * 12, 1.0)  # corners closer than the samples
@example([(1e6, 1e6), (1e6, 1e6 - 2e-7), (1e6 - 2e-7, 1e6 - 2e-7)], False, [1.0] * 12, 1.0)
@example([(0.0, 0.0), (1.0, 0.0)], True, [1.0] * 12, 1e12)
def test_any_points_are_timed_or_refused_in_one_line_within_bounded_memory(small_bounds, xy, timed, gaps, stretch):
    xy = np.array(xy, dtype=float).reshape(-1, 2)
    t = stretch * np.cumsum(gaps[:len(xy)]) if timed else None
    timed_or_refused(t, xy)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.integers(min_value=2, max_value=SMALL["MAX_POINTS"] + 3), st.floats(min_value=1e-3, max_value=30.0),
       st.floats(min_value=0.0, max_value=1.5))
@example(SMALL["MAX_POINTS"] + 1, 0.05, 0.0)  # one point too many
@example(SMALL["MAX_POINTS"], 0.05, 1.0)  # a bend at every point: the sample bound
@example(3, 30.0, 0.0)  # 60 m: the length bound
def test_counts_and_lengths_up_to_and_beyond_the_bounds_are_timed_or_refused(small_bounds, count, step, wiggle):
    """A planner-like polyline: ``count`` points ``step`` apart, turning by up to ``wiggle`` rad."""
    heading = wiggle * np.sin(np.arange(count))
    xy = np.cumsum(step * np.column_stack([np.cos(heading), np.sin(heading)]), axis=0)
    refusal = timed_or_refused(None, xy)
    if count > SMALL["MAX_POINTS"]:
        assert refusal and "points, more than" in refusal
    if (count - 1) * step > SMALL["MAX_GRID"] * P.GRID_STEP:
        assert refusal is not None


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(points())
@example([(0.2, 0.0), (1e308, 1e308)])
@example([(0.2, 0.0), (1e5, 0.0)])
def test_the_topic_s_paths_are_followed_or_refused_in_one_line_with_the_state_unchanged(small_bounds, xy):
    refs = PathReference()
    first = refs.replace(np.array([[0.0, 0.0], [3.0, 0.0]]), SETTINGS)
    refs.take(2.0)
    try:
        new = refs.replace(np.array(xy, dtype=float).reshape(-1, 2), SETTINGS)
    except PathError as exc:
        one_line_refusal(exc)
        assert refs.path is first and refs.t0 == 0.0
        return
    assert refs.t0 == 2.0 and math.isfinite(new.duration)
    assert all(math.isfinite(v) for v in refs.sample(2.0 + new.duration))


def test_a_file_and_the_topic_are_refused_with_the_same_words(tmp_path):
    file = write(tmp_path, "far.csv", "x,y\n0.2,0.0\n1e5,0.0\n")
    with pytest.raises(PathError) as from_file:
        load_path(file, SETTINGS)
    refs = PathReference()
    with pytest.raises(PathError) as from_topic:
        refs.replace(np.array([[0.2, 0.0], [1e5, 0.0]]), SETTINGS)
    assert str(from_file.value) == f"{file}: " + str(from_topic.value).removeprefix("path: ")
