"""bag_recorder stopped by SIGINT/SIGTERM at random moments, crashed, or out
of disk: what was received before the signal is in the bag (counted per
topic against an independent subscriber process), a crash loses at most
about a second, and ``unicycle-bag reindex`` makes what was written
readable again."""
from __future__ import annotations

import os
import random
import re
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from graphutil import run_tool
from helpers.procs import ROOT, Processes, wait_for

pytest.importorskip("rclpy", reason="the recorder tests need rclpy (pip install 'ros-jazzy-rclpy[fastrtps]')")

TOPICS = ("/n0", "/n1", "/n2")
TYPED = " ".join(f"{t}:std_msgs/msg/UInt64" for t in TOPICS)
#: Rounds of PER_ROUND recorders: 12 interrupted recordings in the suite;
#: UNICYCLE_SIGNAL_ROUNDS=7 is the 21 of the stress figures in docs/bags.md.
ROUNDS = int(os.environ.get("UNICYCLE_SIGNAL_ROUNDS", "4"))
PER_ROUND = 3  # recorders at once
#: Per round, the first recorder is signalled at any moment from the match on
#: (0-0.6 s: possibly before the middleware delivered it anything); the others
#: only once their bag on disk holds messages on every topic, so that their
#: stop is exercised with data flowing whatever the load.
ANY_MOMENT = 0.6  # [s]
#: A message the independent subscriber took this long before the signal must
#: be in the bag (the two subscriptions receive each sample within a few ms).
SLACK = 0.05  # [s]
SETTLE = 0.05  # [s] after the publisher matched the recorder, before what it must hold starts


def bag_numbers(bag: Path) -> dict[str, list[int]]:
    """Per topic, the numbers (std_msgs/UInt64 data) of the recorded messages in bag order."""
    from rosbags.highlevel import AnyReader

    out: dict[str, list[int]] = {t: [] for t in TOPICS}
    with AnyReader([bag]) as reader:
        for conn, _, raw in reader.messages():
            out[conn.topic].append(int.from_bytes(bytes(raw)[4:12], "little"))
    return out


def written(bag: Path) -> dict[str, list[int]]:
    """Per topic, the numbers the recorder has written to its bag so far: the
    MCAP read up to the first record cut off (the open chunk reaches the disk
    every FLUSH_PERIOD, 1 s)."""
    from unicycle_control.analysis.bagfile import read_stream

    out: dict[str, list[int]] = {t: [] for t in TOPICS}
    for mcap in bag.glob("*.mcap"):
        found = read_stream(mcap)
        for msg in found.messages:
            channel = found.channels.get(msg.channel_id)
            if channel is not None and channel.topic in out:
                out[channel.topic].append(int.from_bytes(bytes(msg.data)[4:12], "little"))
    return out


def echo_log(path: Path) -> dict[str, list[tuple[float, int]]]:
    """Per topic, (receive time [s, system clock], number) as the independent subscriber logged them."""
    out: dict[str, list[tuple[float, int]]] = {t: [] for t in TOPICS}
    for line in path.read_text().splitlines():
        parts = line.split()
        if len(parts) == 3:
            out[parts[0]].append((float(parts[1]), int.from_bytes(bytes.fromhex(parts[2])[4:12], "little")))
    return out


def recorder(procs: Processes, bag: Path):
    rec = procs.node("bag_recorder", "-p", f"bag:={bag}", "-p", f"topics:={TYPED}")
    return rec


def subscribers(pub) -> int:
    """The publisher's last "subscribers K" line (writer-side matches)."""
    lines = [line for line in pub.out if line.startswith("subscribers ")]
    return int(lines[-1].split()[1]) if lines else 0


_LOG_TIME = re.compile(r"^\[\w+\] \[(\d+\.\d+)\] \[[^\]]*\]: (.*)$")
_MATCHED = re.compile(r"^matched 1 publisher\(s\) on (\S+) ")
_LOSS = re.compile(r"(\S+) (\d+) reported lost by the middleware, (\d+) skipped in the publisher's sequence")


def reader_matched(rec) -> dict[str, float]:
    """Per topic, when [s, system clock] the recorder logged its subscription's match with the publisher."""
    out: dict[str, float] = {}
    for line in rec.err:
        m = _LOG_TIME.match(line)
        found = m and _MATCHED.match(m.group(2))
        if found:
            out.setdefault(found.group(1), float(m.group(1)))
    return out


def recorder_losses(rec) -> dict[str, tuple[int, int]]:
    """Per topic, (reported lost by the middleware, skipped in the sequence) as the recorder said at its end."""
    out: dict[str, tuple[int, int]] = {}
    for line in rec.err:
        if "never reached the recorder" in line:
            for topic, lost, skipped in _LOSS.findall(line):
                out[topic] = (int(lost), int(skipped))
    return out


def matched_all(rec) -> bool:
    return all(any(f"matched 1 publisher(s) on {t} " in line for line in rec.err) for t in TOPICS)


def test_a_signal_at_any_moment_loses_nothing_received_before_it(procs, tmp_path):
    log = tmp_path / "echo.log"
    echo = procs.helper("echo_subscriber.py", str(log), *(f"{t}:std_msgs/msg/UInt64" for t in TOPICS))
    echo.wait_line("subscribed")
    # 500 messages/s per topic in bursts of 5: the subscriptions hold queues
    # at any moment, and the independent subscriber keeps up.
    pub = procs.helper("publish_numbered.py", *TOPICS, "--burst", "5", "--period", "0.01")
    pub.wait_line("publishing")
    rng = random.Random(2026)
    runs, expected_total, lost_total, late_total, before_match, delivered_topics = 0, 0, 0, 0, 0, 0
    data_runs, kept_total, counted_lost = 0, 0, 0
    for r in range(ROUNDS):
        recs = [(tmp_path / f"bag{r}_{i}", recorder(procs, tmp_path / f"bag{r}_{i}")) for i in range(PER_ROUND)]
        # The recorders matched on the publisher's side (the writer sends to a
        # subscription only from then on).
        wait_for(lambda: subscribers(pub) == 1 + PER_ROUND, 30.0, "the publisher to match the recorders")
        t_ready = time.time() + SETTLE
        sent, before_signal = [], []
        for i, (bag, rec) in enumerate(recs):
            if i == 0:  # any moment, data or not
                time.sleep(rng.uniform(0.0, ANY_MOMENT))
                on_disk = None
            else:  # with data on every topic: the middleware delivers to this recorder
                wait_for(lambda: all(written(bag).values()), 30.0, f"{bag.name} to write on every topic",
                         interval=0.1)
                on_disk = written(bag)  # received before the signal, certainly
                time.sleep(rng.uniform(0.05, 0.4))
            sent.append(time.time())  # the clock of the middleware's receive times
            before_signal.append(on_disk)
            rec.signal(rng.choice((signal.SIGINT, signal.SIGTERM)))
        for (bag, rec), t_signal, on_disk in zip(recs, sent, before_signal):
            assert rec.wait(20) == 0, rec.stderr_text()
            got = bag_numbers(bag)
            last = {t: max(got[t], default=-1) for t in TOPICS}
            wait_for(lambda: all(any(n >= last[t] for _, n in echo_log(log)[t]) for t in TOPICS), 30.0,
                     "the independent subscriber to catch up", interval=0.2)
            seen = echo_log(log)
            runs += 1
            if on_disk is not None:
                # What the recorder had written before the signal is all still in the bag.
                data_runs += 1
                for topic in TOPICS:
                    missing = set(on_disk[topic]) - set(got[topic])
                    assert not missing, (bag.name, topic, sorted(missing)[:10])
                    kept_total += len(on_disk[topic])
            matched_at, reported = reader_matched(rec), recorder_losses(rec)
            for topic in TOPICS:
                numbers = got[topic]
                # Every gap in the bag is one the recorder counted as skipped
                # in the publisher's sequence (never delivered to it): it
                # wrote every message it took.
                gaps = sum(b - a - 1 for a, b in zip(numbers[:-1], numbers[1:]))
                assert gaps == reported.get(topic, (0, 0))[1], (bag.name, topic, gaps, rec.stderr_text())
                counted_lost += sum(reported.get(topic, (0, 0)))
                window = {n: t for t, n in seen[topic] if t_ready < t < t_signal - SLACK}
                if not window:  # the independent subscriber itself fell behind (load): nothing to compare
                    continue
                # What the stop must keep: every message received after the
                # recorder's own subscription had matched the publisher (its
                # "matched" line, logged when its executor took the event: no
                # earlier than the match), and, as before, every one from the
                # recorder's last contiguous run of messages on. Before its
                # side of the match a reliable volatile reader drops what
                # arrives (it knows no such writer): those never reach the
                # recorder, and are counted apart.
                start = next((b for a, b in zip(reversed(numbers[:-1]), reversed(numbers[1:])) if b != a + 1),
                             numbers[0] if numbers else None)
                since = matched_at.get(topic, float("inf")) + SLACK
                required = {n for n, t in window.items() if t > since or (start is not None and n >= start)}
                if required:
                    delivered_topics += 1
                lost = required - set(numbers)
                expected_total += len(required)
                lost_total += len(lost)
                before_match += len(set(window) - required - set(numbers))
                late_total += len({n for t, n in seen[topic] if t_ready < t < t_signal and (t > since or (
                    start is not None and n >= start))} - set(numbers))
        wait_for(lambda: subscribers(pub) == 1, 30.0, "the publisher to see the recorders gone")
    print(f"\n{runs} interrupted recordings, {data_runs} of them signalled once their bag held messages on every "
          f"topic ({kept_total} messages written before the signal, all kept); {delivered_topics} of "
          f"{runs * len(TOPICS)} topics with messages to check: {expected_total} messages checked (received by the "
          f"independent subscriber more than {SLACK * 1e3:.0f} ms before the signal, after the recorder's "
          f"subscription had matched or from its last contiguous run on), {lost_total} of them not in the bag "
          f"({late_total} counting everything before the signal); {before_match} received before the recorder's "
          f"subscription matched and not delivered to it; {counted_lost} reported lost or skipped by the recorder")
    assert runs == ROUNDS * PER_ROUND
    # The stop is exercised with data flowing: two thirds of the recordings
    # were stopped only after the recorder had written on every topic (the
    # wait above; whether the middleware had delivered anything by an
    # arbitrary moment depends on the load, so it is not counted on).
    assert data_runs == ROUNDS * (PER_ROUND - 1)
    assert expected_total > 0
    assert lost_total == 0


def test_a_recorder_starved_of_cpu_then_signalled_loses_nothing(procs, tmp_path):
    """The recorder's process is stopped (SIGSTOP: no CPU at all, its
    middleware's threads included) while the publisher goes on, until the
    independent subscriber has received more messages than a keep-last queue
    of the recorder's ``depth`` would hold; then it is signalled and let go
    on. Everything the independent subscriber received before the signal,
    from the recorder's first message on, is in the bag, and the recorder
    reports no loss."""
    log = tmp_path / "echo.log"
    echo = procs.helper("echo_subscriber.py", str(log), *(f"{t}:std_msgs/msg/UInt64" for t in TOPICS))
    echo.wait_line("subscribed")
    pub = procs.helper("publish_numbered.py", *TOPICS, "--burst", "5", "--period", "0.01")
    pub.wait_line("publishing")
    bag = tmp_path / "starved"
    rec = recorder(procs, bag)
    wait_for(lambda: subscribers(pub) == 2, 30.0, "the publisher to match the recorder")
    wait_for(lambda: all(written(bag).values()), 30.0, "the recorder to write on every topic", interval=0.1)
    backlog = 1500  # [messages per topic] more than the default depth (1000): a keep-last queue would drop
    rec.proc.send_signal(signal.SIGSTOP)
    try:
        stopped_at = {t: max((n for _, n in echo_log(log)[t]), default=-1) for t in TOPICS}
        wait_for(lambda: all(max((n for _, n in echo_log(log)[t]), default=-1) >= stopped_at[t] + backlog
                             for t in TOPICS), 60.0, f"{backlog} more messages per topic at the independent "
                 "subscriber", interval=0.1)
        # What the wait saw was received before now; SLACK later it is all
        # "received more than SLACK before the signal", the set checked below.
        time.sleep(SLACK + 0.01)
        t_signal = time.time()
        rec.signal(signal.SIGINT)
    finally:
        rec.proc.send_signal(signal.SIGCONT)
    assert rec.wait(60) == 0, rec.stderr_text()
    got = bag_numbers(bag)
    wait_for(lambda: all(any(n >= max(got[t]) for _, n in echo_log(log)[t]) for t in TOPICS), 30.0,
             "the independent subscriber to catch up", interval=0.2)
    seen = echo_log(log)
    checked = 0
    for topic in TOPICS:
        numbers = got[topic]
        assert numbers == list(range(numbers[0], numbers[0] + len(numbers))), (topic, "a gap in the bag")
        before = {n for t, n in seen[topic] if t < t_signal - SLACK and n >= numbers[0]}
        assert max(before) >= stopped_at[topic] + backlog, topic
        missing = before - set(numbers)
        assert not missing, (topic, len(missing), sorted(missing)[:10])
        checked += len(before)
    assert not any("never reached the recorder" in line for line in rec.err), rec.stderr_text()
    print(f"\nstarved recorder: {checked} messages received by the independent subscriber more than "
          f"{SLACK * 1e3:.0f} ms before the signal, from the recorder's first on, 0 of them not in the bag "
          f"(backlog at the signal: at least {backlog} per topic)")


def test_after_sigkill_reindex_recovers_all_but_the_last_second(procs, tmp_path):
    bag = tmp_path / "killed"
    pub = procs.helper("publish_numbered.py", *TOPICS, "--burst", "10", "--period", "0.01")
    pub.wait_line("publishing")
    rec = recorder(procs, bag)
    wait_for(lambda: matched_all(rec), 30.0, "the recorder to match the publisher")
    time.sleep(2.5)
    rec.signal(signal.SIGKILL)
    rec.wait(10)
    assert not (bag / "metadata.yaml").exists()
    analyze = run_tool("tools.analyze", bag, timeout=60)
    assert analyze.returncode == 2 and f"unicycle-bag reindex {bag}" in analyze.stderr
    assert len(analyze.stderr.strip().splitlines()) == 1
    player = procs.node("bag_player", "-p", f"bag:={bag}")
    assert player.wait(30) == 2
    assert len(player.err) == 1 and f"unicycle-bag reindex {bag}" in player.err[0], player.stderr_text()
    fixed = run_tool("tools.bag", "reindex", bag, timeout=60)
    assert fixed.returncode == 0, fixed.stderr
    assert (bag / "metadata.yaml").is_file()
    got = bag_numbers(bag)
    # 2.5 s at 1000 messages/s per topic; chunks closed every second: at
    # least the first second (allowing the scheduler half a second more).
    for topic in TOPICS:
        numbers = got[topic]
        assert numbers == list(range(numbers[0], numbers[0] + len(numbers)))
        assert len(numbers) >= 500, (topic, len(numbers))


def test_reindex_rebuilds_a_truncated_run_bag_that_analysis_then_reads(tmp_path):
    from unicycle_control import params as P
    from unicycle_control.analysis.bag import analyze, write_simulation_bag
    from unicycle_control.analysis.bagfile import reindex
    from unicycle_control.core.simulation import Experiment, simulate
    from unicycle_control.tools.options import apply_case

    params = apply_case(P.all_defaults(), 3, duration=100.0)  # 2.3 MB: chunks of 1 MiB
    bag = write_simulation_bag(tmp_path / "run", simulate(Experiment.from_params(3, params)), params)
    full = analyze(bag).summary
    (mcap,) = bag.glob("*.mcap")
    (bag / "metadata.yaml").unlink()
    data = mcap.read_bytes()
    mcap.write_bytes(data[: int(len(data) * 0.9)])  # the summary and part of the last chunk gone
    directory, kept, found = reindex(bag)
    assert directory == bag and not found.complete and 0 < kept
    run = analyze(bag)
    assert 0 < run.summary["steps"] <= full["steps"]


def test_flipped_bytes_in_a_bag_are_one_line_for_the_player(procs, tmp_path):
    from unicycle_control import params as P
    from unicycle_control.analysis.bag import write_simulation_bag
    from unicycle_control.core.simulation import Experiment, simulate
    from unicycle_control.tools.options import apply_case

    params = apply_case(P.all_defaults(), 1, duration=5.0)
    bag = write_simulation_bag(tmp_path / "run", simulate(Experiment.from_params(1, params)), params)
    (mcap,) = bag.glob("*.mcap")
    data = bytearray(mcap.read_bytes())
    rnd = random.Random(5)
    for i in rnd.sample(range(200, len(data) // 2), 64):
        data[i] ^= 0xFF
    mcap.write_bytes(bytes(data))
    player = procs.node("bag_player", "-p", f"bag:={bag}", "-p", "rate:=100.0")
    status = player.wait(60)
    lines = [line for line in player.err if line and "[INFO]" not in line]
    assert status != 0 and len(lines) == 1 and str(bag) in lines[0] and "Traceback" not in player.stderr_text(), \
        player.stderr_text()


def test_a_full_disk_is_one_line_and_the_partial_bag_reindexes(procs, tmp_path):
    """The disk fills up (here: the file size limit, RLIMIT_FSIZE, which fails
    writes the same way with EFBIG) while recording."""
    bag = tmp_path / "full"
    limit = 400_000

    def small_disk() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    pub = procs.helper("publish_numbered.py", *TOPICS, "--burst", "10", "--period", "0.01")
    pub.wait_line("publishing")
    cmd = [sys.executable, "-m", "unicycle_control.nodes.bag_recorder", "--ros-args", "-p", f"bag:={bag}",
           "-p", f"topics:={TYPED}"]
    rec = subprocess.Popen(cmd, cwd=ROOT, env=os.environ.copy(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           text=True, preexec_fn=small_disk)
    try:
        _, err = rec.communicate(timeout=60)  # it stops by itself once a write fails
    finally:
        if rec.poll() is None:
            rec.kill()
    errors = [line for line in err.splitlines() if "ERROR" in line or "error" in line]
    assert rec.returncode == 1 and len(errors) == 1 and "Traceback" not in err, err
    assert "File too large" in errors[0] and f"unicycle-bag reindex {bag}" in errors[0]
    fixed = run_tool("tools.bag", "reindex", bag, timeout=60)
    assert fixed.returncode == 0, fixed.stderr
    got = bag_numbers(bag)
    assert all(got[t] == list(range(got[t][0], got[t][0] + len(got[t]))) for t in TOPICS if got[t])
    assert sum(map(len, got.values())) > 0
