"""unicycle-analyze on bags written from offline runs in the layout of
docs/interfaces.md: the same indexes as simulate() / unicycle-sim, figures,
comparison, and one-line errors for what is not a usable bag."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from graphutil import run_tool
from unicycle_control import params as P
from unicycle_control.analysis import bag as B
from unicycle_control.tools.options import apply_case
from unicycle_control.core.metrics import INDEX_KEYS, performance_indexes
from unicycle_control.core.simulation import Experiment, simulate
from unicycle_control.core.trajectory import Trajectory

ROOT = Path(__file__).resolve().parents[1]
SUMMARY_KEYS = (*INDEX_KEYS, "theta_hat_final", "case", "saturation", "noise", "duration", "steps")


def run_params(case: int, duration: float, **kw) -> dict:
    params = apply_case(P.all_defaults(), case, duration=duration, saturation=kw.pop("saturation", None),
                        noise=kw.pop("noise", None), seed=kw.pop("seed", None))
    for key, value in kw.items():  # node.name=value
        node, name = key.split("__")
        params[node][name] = value
    return params


def sim_bag(tmp_path: Path, name: str, case: int, duration: float, **kw):
    params = run_params(case, duration, **kw)
    result = simulate(Experiment.from_params(case, params))
    path = B.write_simulation_bag(tmp_path / name, result, params)
    return path, result


def analyze_cli(*args: str) -> subprocess.CompletedProcess:
    return run_tool("tools.analyze", *args, timeout=120)


def assert_same_summary(got: dict, want: dict, tol: float = 1e-9) -> None:
    for key in SUMMARY_KEYS:
        a, b = got[key], want[key]
        if isinstance(b, float):
            assert a == pytest.approx(b, rel=tol, abs=tol), key
        elif isinstance(b, list):
            assert np.allclose(a, b, rtol=tol, atol=tol), (key, a, b)
        else:
            assert a == b, key


@pytest.mark.parametrize(
    "case, kw",
    [(1, {}), (2, {"saturation": "tanh"}), (3, {}), (3, {"noise": True, "seed": 7})],
    ids=["case1", "case2-tanh", "case3", "case3-noise"],
)
def test_indexes_from_the_bag_equal_the_offline_run(tmp_path, case, kw):
    """30 s with adaptation from 15 s, so both index halves and the final
    estimate (one adaptive step after the last published one) are checked."""
    path, result = sim_bag(tmp_path, "run", case, 30.0, dynamic_compensator__adapt_start=15.0, **kw)
    run = B.analyze(path)
    assert_same_summary(run.summary, result.summary())
    for key in ("t", "x", "y", "psi", "u", "w", "xd", "yd", "ud", "wd", "u_ref", "w_ref", "d"):
        assert np.allclose(run.series[key], result.series[key], rtol=1e-12, atol=1e-12), key
    if case == 3:
        assert np.allclose(run.series["theta_hat"], result.series["theta_hat"], rtol=0, atol=1e-15)
    assert run.summary["source"] == "ground_truth" and run.notes == []


def test_cli_json_matches_unicycle_sim_json(tmp_path):
    """Both tools as a user runs them: same keys, same values."""
    params = run_params(3, 20.0)
    path = B.write_simulation_bag(tmp_path / "run", simulate(Experiment.from_params(3, params)), params)
    proc = analyze_cli(str(path), "--json")
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    sim = run_tool("tools.simulate", "--case", "3", "--duration", "20", "--json", timeout=120)
    want = json.loads(sim.stdout)
    assert set(want) <= set(got)
    assert_same_summary(got, want)


def test_resent_steps_count_once(tmp_path):
    """Lockstep resends repeat a step's messages; the analysis takes each stamp once."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer

    path, result = sim_bag(tmp_path, "run", 3, 10.0)
    dup = tmp_path / "dup"
    with AnyReader([path]) as reader, Writer(dup, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=reader.typestore) for c in reader.connections}
        stamp_of_step = 0
        for c, t, raw in reader.messages():
            writer.write(conns[c.id], t, raw)
            step = t // 100_000_000
            if step in (3, 40) and c.topic != "/clock":  # step 3 and 40 sent twice, in full
                writer.write(conns[c.id], t + 50, raw)
            stamp_of_step = step
    shutil.copy(path / B.PARAMS_FILE, dup / B.PARAMS_FILE)
    assert stamp_of_step == 99
    assert_same_summary(B.analyze(dup).summary, result.summary())


def test_window_sums_only_its_steps(tmp_path):
    path, result = sim_bag(tmp_path, "run", 3, 30.0, dynamic_compensator__adapt_start=15.0)
    run = B.analyze(path, window=(5.0, 20.0))
    s = result.series
    keep = (s["t"] >= 5.0) & (s["t"] < 20.0)
    want = performance_indexes(s["t"][keep], s["d"][keep], s["u"][keep], s["w"][keep], 0.1, 15.0)
    for key in INDEX_KEYS:
        assert run.summary[key] == pytest.approx(want[key], rel=1e-12), key
    assert run.summary["steps"] == int(keep.sum()) == 150


def test_without_ground_truth_odom_stands_in_and_says_so(tmp_path):
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer

    path, result = sim_bag(tmp_path, "run", 2, 10.0)
    cut = tmp_path / "no_truth"
    with AnyReader([path]) as reader, Writer(cut, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        keep = [c for c in reader.connections if c.topic != "/ground_truth"]
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=reader.typestore) for c in keep}
        for c, t, raw in reader.messages(connections=keep):
            writer.write(conns[c.id], t, raw)
    shutil.copy(path / B.PARAMS_FILE, cut / B.PARAMS_FILE)
    proc = analyze_cli(str(cut), "--json")
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    assert got["source"] == "odom"
    assert "no ground_truth" in proc.stderr and "odom" in proc.stderr
    assert_same_summary(got, result.summary())  # no noise: odom is the truth


def test_options_override_the_params_file_and_defaults_apply_without_one(tmp_path):
    path, result = sim_bag(tmp_path, "run", 3, 20.0, dynamic_compensator__adapt_start=8.0)
    base = B.analyze(path)
    assert base.summary["iae_before_adaptation"] == pytest.approx(result.summary()["iae_before_adaptation"])
    moved = B.analyze(path, adapt_start=12.0)
    s = result.series
    assert moved.summary["iae_before_adaptation"] == pytest.approx(float(np.sum(s["d"][s["t"] < 12.0]) * 0.1))
    assert moved.summary["iae"] == pytest.approx(base.summary["iae"])
    other_a = B.analyze(path, a=0.3)
    assert other_a.summary["iae"] != pytest.approx(base.summary["iae"])
    (path / B.PARAMS_FILE).unlink()
    bare = B.analyze(path, adapt_start=8.0)
    assert any("params.yaml" in n for n in bare.notes)
    assert bare.summary["case"] == 3 and bare.summary["saturation"] is None
    assert bare.summary["steps"] == 199  # no duration known: the last state (t = 19.9 s) is taken as t_N
    for key in ("iae", "energy"):
        assert bare.summary[key] == pytest.approx(result.summary()[key], rel=0.02)


def test_a_bag_with_the_old_excitation_center_analyzes_as_the_same_run_with_offset(tmp_path, capsys):
    """A bag's params.yaml with the old name reference_trajectory.excitation_center
    c (the excitation centred on offset + c) is read with that meaning
    (offset + c), noted once on stderr, and analyzes as the same run written
    with offset."""
    path, _ = sim_bag(tmp_path, "run", 3, 20.0, reference_trajectory__trajectory="excitation",
                      reference_trajectory__offset=[1.5, -0.5])
    written = (path / B.PARAMS_FILE).read_text()
    want = B.analyze(path)
    old = written.replace("    offset: [1.5, -0.5]\n", "    offset: [1.0, 0.0]\n    excitation_center: [0.5, -0.5]\n")
    assert old != written
    (path / B.PARAMS_FILE).write_text(old)
    capsys.readouterr()
    got = B.analyze(path)
    params = B.load_run_params(path)
    err = capsys.readouterr().err
    assert_same_summary(got.summary, want.summary, tol=0)
    (tmp_path / "now.yaml").write_text(written)
    assert params == P.load_params_file(tmp_path / "now.yaml")
    traj, centred = Trajectory.from_params(params["reference_trajectory"]), Trajectory(kind="excitation")
    for t in (0.0, 3.3, 17.0):  # the old formula: offset + c + p(phi)
        assert tuple(traj.sample(t)[:2]) == pytest.approx((centred.sample(t)[0] + 1.5, centred.sample(t)[1] - 0.5))
    notes = [line for line in err.splitlines() if "excitation_center" in line]
    assert len(notes) == 1 and str(path / B.PARAMS_FILE) in notes[0] and "write offset" in notes[0], err
    assert "read as offset: [1.5, -0.5]" in notes[0], notes[0]


@pytest.mark.parametrize("scale, source", [(1.0, "paper"), (1.2, "identified")], ids=["paper-start", "other-start"])
def test_a_case_iii_bag_recorded_without_theta_source_analyzes_as_its_compensator_compensated(
        tmp_path, capsys, scale, source):
    """A params set recorded without dynamic_compensator.theta_source is a
    run whose compensator compensated from its theta_hat0: the bag reads it
    so ('paper' for the paper's start, else 'identified'), noted once on
    stderr, and gives the theta_hat_final of the run, not that of a
    pass-through (the default 'none')."""
    theta_hat0 = [v * scale for v in P.defaults("dynamic_compensator")["theta_hat0"]]
    path, result = sim_bag(tmp_path, "run", 3, 10.0, dynamic_compensator__theta_hat0=theta_hat0,
                           dynamic_compensator__adapt_start=0.0)
    written = (path / B.PARAMS_FILE).read_text()
    old = written.replace("    theta_source: paper\n", "")
    assert old != written and "theta_source" not in old
    (path / B.PARAMS_FILE).write_text(old)
    capsys.readouterr()
    got = B.analyze(path)
    params = B.load_run_params(path)
    err = capsys.readouterr().err
    assert params["dynamic_compensator"]["theta_source"] == source
    assert got.summary["theta_hat_final"] == pytest.approx(list(result.theta_hat_final), rel=1e-9, abs=1e-12)
    assert got.summary["theta_hat_final"] != pytest.approx(list(got.series["theta_hat"][-1]), rel=1e-9), \
        "the last step adapts the estimate: a pass-through would hold it"
    notes = [line for line in err.splitlines() if "theta_source" in line]
    assert len(notes) == 1 and str(path / B.PARAMS_FILE) in notes[0], err
    assert notes[0].startswith("note: ") and f"read as theta_source: {source}" in notes[0], notes[0]
    # A parameters file given to a tool or node is not a record: a missing theta_source is the default.
    assert P.load_params_file(path / B.PARAMS_FILE)["dynamic_compensator"]["theta_source"] == "none"


def test_a_bag_recorded_with_theta_source_is_read_as_recorded_without_a_note(tmp_path, capsys):
    path, _ = sim_bag(tmp_path, "run", 3, 5.0, dynamic_compensator__theta_source="none")
    capsys.readouterr()
    assert B.load_run_params(path)["dynamic_compensator"]["theta_source"] == "none"
    assert "theta_source" not in capsys.readouterr().err


def test_several_bags_give_one_table_and_overlay_plots(tmp_path):
    a, ra = sim_bag(tmp_path, "tanh", 3, 15.0, saturation="tanh")
    b, rb = sim_bag(tmp_path, "sinatan", 3, 15.0, saturation="sinatan")
    plots = tmp_path / "plots"
    proc = analyze_cli(str(a), str(b), "--plots", str(plots))
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert lines[0].startswith("| bag | case | saturation") and len(lines) == 4
    assert lines[2].startswith("| tanh | 3 | tanh") and lines[3].startswith("| sinatan | 3 | sinatan")
    for name in ("compare_distance_error.png", "compare_path.png", "tanh/path.png", "tanh/parameters.png",
                 "sinatan/distance_error.png", "sinatan/series.csv"):
        assert (plots / name).is_file(), name
    for png in plots.rglob("*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    proc = analyze_cli(str(a), str(b), "--json")
    data = json.loads(proc.stdout)
    assert isinstance(data, list) and len(data) == 2
    assert_same_summary(data[0], ra.summary())
    assert_same_summary(data[1], rb.summary())


def test_plots_of_one_bag_are_the_papers_figures(tmp_path):
    path, _ = sim_bag(tmp_path, "run", 3, 12.0)
    proc = analyze_cli(str(path), "--plots", str(tmp_path / "fig"))
    assert proc.returncode == 0, proc.stderr
    names = {p.name for p in (tmp_path / "fig").iterdir()}
    assert {"path.png", "distance_error.png", "xy_tracking.png", "velocities.png", "parameters.png", "series.csv"} <= names
    assert "theta_hat_final" in proc.stdout


def _one_line_error(proc: subprocess.CompletedProcess, *needles: str) -> None:
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


def test_bad_input_gets_one_line_naming_what_is_wrong(tmp_path):
    path, _ = sim_bag(tmp_path, "good", 3, 5.0)
    (tmp_path / "empty_dir").mkdir()
    (tmp_path / "junk.mcap").write_bytes(b"this is not an mcap file at all" * 10)
    truncated = tmp_path / "truncated"
    shutil.copytree(path, truncated)
    (mcap,) = truncated.glob("*.mcap")
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    _one_line_error(analyze_cli(str(tmp_path / "nope")), "no such bag", "nope")
    _one_line_error(analyze_cli(str(tmp_path / "empty_dir")), "not a bag", "metadata.yaml")
    _one_line_error(analyze_cli(str(tmp_path / "junk.mcap")), "cannot read bag", "junk.mcap")
    _one_line_error(analyze_cli(str(truncated)), "cannot read bag", "truncated")
    _one_line_error(analyze_cli(str(path), "--window", "3", "1"), "--window")
    _one_line_error(analyze_cli(str(path), "--a", "-1"), "--a")


def test_a_bag_without_the_needed_topics_names_them(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    Time = ts.types["builtin_interfaces/msg/Time"]
    only_clock = tmp_path / "only_clock"
    with Writer(only_clock, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/clock", "rosgraph_msgs/msg/Clock", typestore=ts)
        for k in range(3):
            msg = ts.types["rosgraph_msgs/msg/Clock"](clock=Time(sec=k, nanosec=0))
            writer.write(conn, k, ts.serialize_cdr(msg, msg.__msgtype__))
    _one_line_error(analyze_cli(str(only_clock)), "no messages on reference", "/clock")

    path, _ = sim_bag(tmp_path, "run", 1, 5.0)
    no_odom = tmp_path / "no_odom"
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader, Writer(no_odom, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        keep = [c for c in reader.connections if c.topic not in ("/ground_truth", "/odom")]
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=reader.typestore) for c in keep}
        for c, t, raw in reader.messages(connections=keep):
            writer.write(conns[c.id], t, raw)
    _one_line_error(analyze_cli(str(no_odom)), "ground_truth or odom")


@pytest.mark.parametrize("case", [1, 3])
def test_a_simulation_bag_has_the_graphs_topics_and_the_recorder_records_them_all(tmp_path, case):
    """graph.run_topics is the one list of a case's topics: the offline bag writes them (and no
    other), a step's messages in its order, and bag_recorder's default topics hold each with its type."""
    from rosbags.highlevel import AnyReader

    from unicycle_control import graph as G

    path, _ = sim_bag(tmp_path, f"case{case}", case, 0.2)
    with AnyReader([path]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        first = [c.topic for c, _, _ in reader.messages()][:len(types)]
    want = {f"/{name}": msgtype for name, msgtype in G.run_topics(case).items()}
    assert types == want and first == list(want)
    recorded = dict(t.split(":", 1) for t in P.defaults("bag_recorder")["topics"].split() if ":" in t)
    for name, msgtype in G.TOPIC_TYPES.items():
        assert recorded.get("/clock" if name == "clock" else name) == msgtype, name


def test_simulation_bag_reads_with_the_mcap_library_too(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path, result = sim_bag(tmp_path, "run", 3, 3.0)
    (mcap,) = path.glob("*.mcap")
    with open(mcap, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        truth = [m for _, ch, _, m in reader.iter_decoded_messages(topics=["/ground_truth"])]
    assert len(truth) == 30
    assert truth[5].header.stamp.nanosec == 500_000_000 and truth[5].child_frame_id == "base_link"


def _wall_bag(path: Path, wall: Path, params, drop_references: int = 0) -> None:
    """The simulation bag ``path`` as a real-time recording: wall-clock
    stamps, each node's clock its own (a few ms apart), without /clock and
    without the first ``drop_references`` references (a recorder that
    matched the reference late)."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer

    epoch = 1_700_000_000 * 10**9
    skew = {"/reference": -3_000_000, "/cmd_vel_desired": 4_000_000, "/cmd_vel": 5_000_000}
    with AnyReader([path]) as reader, Writer(wall, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        ts = reader.typestore
        keep = [c for c in reader.connections if c.topic != "/clock"]
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=ts) for c in keep}
        references = 0
        for c, t, raw in reader.messages(connections=keep):
            if c.topic == "/reference":
                references += 1
                if references <= drop_references:
                    continue
            if c.topic != "/theta_hat":
                msg = ts.deserialize_cdr(raw, c.msgtype)
                ns = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec + epoch + skew.get(c.topic, 0)
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 10**9)
                raw = ts.serialize_cdr(msg, c.msgtype)
            writer.write(conns[c.id], t + epoch, raw)
    for values in params.values():
        values["lockstep"] = False
    (wall / B.PARAMS_FILE).write_text(P.render_params_yaml(params))


def test_real_time_bag_matches_by_time_not_by_equal_stamps(tmp_path):
    """Real time: wall-clock stamps, each node its own. The reference in force
    (stamped before the odometry) and the commands sent during the step are
    taken; the indexes are those of the same run."""
    path, result = sim_bag(tmp_path, "run", 3, 10.0, dynamic_compensator__adapt_start=5.0)
    wall = tmp_path / "wall"
    _wall_bag(path, wall, run_params(3, 10.0, dynamic_compensator__adapt_start=5.0))
    run = B.analyze(wall)
    want = result.summary()
    for key in INDEX_KEYS:
        assert run.summary[key] == pytest.approx(want[key], rel=1e-9), key
    assert run.summary["steps"] == 100 and run.summary["period"] == pytest.approx(0.1)
    for key in ("t", "xd", "ud", "wd", "u_ref", "w_ref"):
        assert np.allclose(run.series[key], result.series[key], rtol=1e-12, atol=1e-12), key
    assert np.allclose(run.series["theta_hat"], result.series["theta_hat"])


def test_a_real_time_recording_that_missed_the_first_references_keeps_the_run_s_t0(tmp_path):
    """A recorder discovered by the reference late misses its first
    messages: each reference's trajectory time dates the start, so t = 0
    and every step's t stay the run's, and the steps before the first
    recorded reference are left out (a note says so)."""
    path, result = sim_bag(tmp_path, "run", 1, 10.0)
    full, late = tmp_path / "full", tmp_path / "late"
    _wall_bag(path, full, run_params(1, 10.0))
    _wall_bag(path, late, run_params(1, 10.0), drop_references=20)
    whole, missed = B.analyze(full, window=(3.0, 10.0)), B.analyze(late, window=(3.0, 10.0))
    for key in ("t", "d", "xd"):
        assert np.array_equal(missed.series[key], whole.series[key]), key
    assert missed.summary["iae"] == whole.summary["iae"]
    assert B.analyze(late).series["t"][0] == pytest.approx(2.0)
    assert any("have no reference before them" in note for note in B.analyze(late).notes)


def _rewrite(src: Path, dst: Path, topic: str, index: int, change) -> None:
    """Copy a bag, passing message ``index`` of ``topic`` through ``change(raw, typestore, msgtype)``."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer

    with AnyReader([src]) as reader, Writer(dst, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=reader.typestore) for c in reader.connections}
        seen = 0
        for c, t, raw in reader.messages():
            if c.topic == topic:
                if seen == index:
                    raw = change(bytes(raw), reader.typestore, c.msgtype)
                seen += 1
            writer.write(conns[c.id], t, raw)
    shutil.copy(src / B.PARAMS_FILE, dst / B.PARAMS_FILE)


def _with_nan(raw: bytes, ts, msgtype: str) -> bytes:
    msg = ts.deserialize_cdr(raw, msgtype)
    if msgtype.endswith("Odometry"):
        msg.pose.pose.position.x = float("nan")
    else:
        msg.points[0].transforms[0].translation.y = float("nan")
    return ts.serialize_cdr(msg, msgtype)


@pytest.mark.parametrize("topic, change, needle", [
    ("/ground_truth", lambda raw, ts, t: b"", "cannot decode message 7 on ground_truth"),
    ("/ground_truth", lambda raw, ts, t: raw[:4] + bytes(reversed(raw[4:40])), "message 7 on ground_truth"),
    ("/ground_truth", _with_nan, "message 7 on ground_truth (nav_msgs/msg/Odometry) holds a non-finite value"),
    ("/reference", _with_nan, "message 7 on reference (trajectory_msgs/msg/MultiDOFJointTrajectory) holds a non-finite"),
], ids=["empty", "garbage", "nan-truth", "nan-reference"])
def test_a_bad_message_is_one_line_naming_its_topic_and_index(tmp_path, topic, change, needle):
    path, _ = sim_bag(tmp_path, "good", 2, 3.0)
    bad = tmp_path / "bad"
    _rewrite(path, bad, topic, 7, change)
    proc = analyze_cli(str(bad), "--json")
    _one_line_error(proc, needle)


def test_a_fifo_as_a_bag_is_refused_without_hanging(tmp_path):
    fifo = tmp_path / "run.mcap"
    os.mkfifo(fifo)
    _one_line_error(analyze_cli(str(fifo)), str(fifo), "FIFO")
    directory = tmp_path / "dir"
    directory.mkdir()
    (directory / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    os.mkfifo(directory / "dir.mcap")
    _one_line_error(analyze_cli(str(directory)), "FIFO")
