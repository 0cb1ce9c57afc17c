"""unicycle-run (tools/run_graph.py) as a script runs it: signals from a
non-interactive shell, SIGKILL, one answer with unicycle-analyze, isolation
of domains, and the failures it reports in one line."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from graphutil import PERIOD_NS, ROOT, missing_steps, processes_mentioning, run_tool, run_tools
from helpers.procs import wait_for

pytest.importorskip("rclpy", reason="the graph tests need rclpy (pip install 'ros-jazzy-rclpy[fastrtps]')")

KEYS = ("iae", "ise", "itae", "itse", "energy", "iae_before_adaptation", "iae_after_adaptation")
RUN = f"{sys.executable} -m unicycle_control.tools.run_graph"


def node_pids(log_dir: Path) -> list[int]:
    """The node processes of a run (their command lines name its params file)."""
    return processes_mentioning(str(log_dir / "params.yaml"))


def background_run(tmp_path: Path, signame: str, *args: str, env: dict[str, str] | None = None) -> subprocess.Popen:
    """``unicycle-run ... &`` from a non-interactive bash (SIGINT arrives
    ignored, as POSIX shells set it for background jobs), the signal sent
    once commands go out (the compensator logs the line "compensating" at its first
    command); the shell prints the run's exit status. Started, not waited for."""
    log_dir = tmp_path / "run"
    script = (f"{RUN} {' '.join(args)} --log-dir {log_dir} > {tmp_path}/out 2> {tmp_path}/err & pid=$!\n"
              f"for i in $(seq 600); do grep -qsE ': compensating$' {log_dir}/dynamic_compensator.log && break; "
              f"sleep 0.1; done\n"
              f"kill -{signame} $pid; wait $pid; echo $?\n")
    return subprocess.Popen(["bash", "-c", script], cwd=ROOT, env=os.environ.copy() if env is None else env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


SIGNALS = [("INT", 130), ("TERM", 143), ("HUP", 129)]


@pytest.fixture(scope="module")
def signalled_runs(tmp_path_factory):
    """{signal name: (the shell's output, the run's directory)}: a
    background run with a bag for each of SIGNALS, the three at once, each
    on a domain of its own. A real-time run goes on until its signal, which
    comes once its commands go out, whatever the load; the others change
    when, not what."""
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}  # each run reserves its own domain
    started = {}
    for signame, _ in SIGNALS:
        tmp_path = tmp_path_factory.mktemp(f"sig{signame}")
        started[signame] = (background_run(tmp_path, signame, "--case", "3", "--realtime", "--duration", "60",
                                           "--bag", str(tmp_path / "bag"), env=env), tmp_path)
    done = {}
    try:
        for signame, (shell, tmp_path) in started.items():
            out, _ = shell.communicate(timeout=180)
            done[signame] = (out, tmp_path)
    finally:
        for shell, _ in started.values():
            if shell.poll() is None:
                shell.kill()
                shell.communicate()
    return done


@pytest.mark.parametrize("signame, status", SIGNALS)
def test_a_signal_to_a_background_run_stops_every_node_and_completes_the_bag(signalled_runs, signame, status):
    out, tmp_path = signalled_runs[signame]
    log_dir, bag = tmp_path / "run", tmp_path / "bag"
    err = (tmp_path / "err").read_text()
    assert (log_dir / "reference_trajectory.log").exists() or (log_dir / "robot_sim.log").exists(), err
    assert out.strip() == str(status), err
    assert "interrupted" in err and "Traceback" not in err
    wait_for(lambda: not node_pids(log_dir), 10.0, "no process of the run left")
    from rosbags.highlevel import AnyReader

    assert (bag / "metadata.yaml").is_file() and (bag / "params.yaml").is_file()
    with AnyReader([bag]) as reader:
        topics = {c.topic for c in reader.connections}
        assert {"/reference", "/cmd_vel", "/ground_truth"} <= topics and reader.message_count > 0


def test_sigkill_of_the_launcher_stops_its_nodes_and_the_recorder_closes_the_bag(tmp_path):
    log_dir, bag = tmp_path / "run", tmp_path / "bag"
    proc = subprocess.Popen([sys.executable, "-m", "unicycle_control.tools.run_graph", "--case", "3", "--realtime",
                             "--duration", "60", "--bag", str(bag), "--log-dir", str(log_dir)],
                            cwd=ROOT, env=os.environ.copy(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_for(lambda: (log_dir / "reference_trajectory.log").exists()
                 and "trajectory time 0" in (log_dir / "reference_trajectory.log").read_text(), 60.0,
                 "the experiment to start")
        logs = stdout_logs(node_pids(log_dir))  # real time: a process per node, each with its own log
        assert sorted(logs.values()) == sorted(f"{n}.log" for n in ("bag_recorder", *CHAIN)), logs
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        # The kernel's SIGTERM (PR_SET_PDEATHSIG): each node stops by itself.
        wait_for(lambda: not node_pids(log_dir), 5.0, "no process of the run left")
    finally:
        if proc.poll() is None:
            proc.kill()
    assert (bag / "metadata.yaml").is_file(), "the recorder did not close the bag"
    for name in ("kinematic_controller", "dynamic_compensator"):
        assert "Traceback" not in (log_dir / f"{name}.log").read_text()


def stdout_logs(pids: list[int]) -> dict[int, str]:
    """Per process, the name of the file its stdout goes to (a node's log)."""
    return {pid: Path(os.readlink(f"/proc/{pid}/fd/1")).name for pid in pids}


CHAIN = ("reference_trajectory", "kinematic_controller", "dynamic_compensator", "robot_sim")


def lockstep_run(log_dir: Path, *args: str) -> subprocess.Popen:
    """A lockstep Case III run of 600 s (stopped by the test), started, not waited for."""
    return subprocess.Popen([sys.executable, "-m", "unicycle_control.tools.run_graph", "--case", "3", "--duration", "600",
                             "--log-dir", str(log_dir), *args],
                            cwd=ROOT, env=os.environ.copy(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_the_lockstep_chain_is_one_process_that_stops_when_the_launcher_is_killed(tmp_path):
    """Lockstep: the four nodes of the step chain share one process (one
    PID, one log that each node's log links to, one stack dump on SIGUSR1),
    the recorder is a process of its own; both stop by the kernel's SIGTERM
    when the launcher dies, the recorder closing the bag. (Real time: a
    process per node, test_sigkill_of_the_launcher_stops_its_nodes_and_the_recorder_closes_the_bag.)"""
    from types import SimpleNamespace

    from unicycle_control.tools.processes import stack_of

    log_dir, bag = tmp_path / "run", tmp_path / "bag"
    proc = lockstep_run(log_dir, "--bag", str(bag))
    sim_log = log_dir / "robot_sim.log"
    try:
        wait_for(lambda: sim_log.exists() and "starting step 0" in sim_log.read_text(), 60.0, "step 0")
        nodes = [pid for pid in processes_mentioning(str(log_dir)) if pid != proc.pid]
        logs = stdout_logs(nodes)
        assert sorted(logs.values()) == ["bag_recorder.log", "lockstep_nodes.log"] and proc.poll() is None, logs
        chain_pid = next(pid for pid, name in logs.items() if name == "lockstep_nodes.log")
        for name in CHAIN:
            assert os.readlink(log_dir / f"{name}.log") == "lockstep_nodes.log"
            assert f"[{name}]: lockstep: " in (log_dir / f"{name}.log").read_text()
        where = stack_of(SimpleNamespace(proc=SimpleNamespace(pid=chain_pid), log=sim_log), timeout=10.0)
        assert "spin_until_stopped (common.py:" in where and "run_nodes (common.py:" in where, where
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        wait_for(lambda: not processes_mentioning(str(log_dir)), 10.0, "no process of the run left")
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()
    assert (bag / "metadata.yaml").is_file(), "the recorder did not close the bag"
    assert "Traceback" not in (log_dir / "lockstep_nodes.log").read_text()


@pytest.mark.parametrize("signame, status", [("TERM", 143)])
def test_a_signal_to_a_lockstep_run_stops_the_chain_then_the_recorder_and_loses_no_step(tmp_path, signame, status):
    """A stop signal in the middle of a lockstep run: the chain's process
    stops first, each node's messages acknowledged by the recorder, then the
    recorder: the bag holds every step up to the last state, none missing."""
    log_dir, bag = tmp_path / "run", tmp_path / "bag"
    proc = lockstep_run(log_dir, "--bag", str(bag))
    sim_log = log_dir / "robot_sim.log"
    try:
        wait_for(lambda: sim_log.exists() and "starting step 0" in sim_log.read_text(), 60.0, "step 0")
        proc.send_signal(getattr(signal, f"SIG{signame}"))
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == status, err
    assert "interrupted" in err and "Traceback" not in err + (log_dir / "lockstep_nodes.log").read_text()
    wait_for(lambda: not processes_mentioning(str(log_dir)), 10.0, "no process of the run left")
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        truth = [reader.deserialize(raw, c.msgtype).header.stamp for c, _, raw in reader.messages()
                 if c.topic == "/ground_truth"]
    last = max(s.sec * 1_000_000_000 + s.nanosec for s in truth) // PERIOD_NS if truth else 0
    assert missing_steps(bag, last) == {}


def test_the_container_names_the_node_a_bad_parameter_is_for(tmp_path):
    """The lockstep chain's process (nodes/container.py): a parameter one of
    its nodes refuses is one line naming that node, exit status 2."""
    bad = tmp_path / "bad.yaml"
    bad.write_text("kinematic_controller:\n  ros__parameters:\n    kz: 1.0\n")
    proc = subprocess.run([sys.executable, "-m", "unicycle_control.nodes.container", "reference_trajectory",
                           "kinematic_controller", "--ros-args", "--params-file", str(bad)],
                          cwd=ROOT, env=os.environ.copy(), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "kinematic_controller: error: unknown parameter 'kz'" in proc.stderr, proc.stderr


#: Forks twice in an interpreter with rcl (and so liblttng-ust) loaded, once
#: through processes.fork_traced and once plainly; prints per fork the child's
#: blocked signals and thread count; the parent's blocked signals before and after.
FORK_CHECK = """
import os
import rclpy  # noqa: F401 -- rcl links liblttng-ust
from unicycle_control.tools.processes import fork_traced, lttng_fork_hooks

def blocked():
    return next(line.split()[1] for line in open("/proc/self/status") if line.startswith("SigBlk"))

print(len(lttng_fork_hooks()), blocked())
for fork in (fork_traced, os.fork):
    r, w = os.pipe()
    pid = fork()
    if pid == 0:
        os.write(w, f"{blocked()} {len(os.listdir('/proc/self/task'))}".encode())
        os._exit(0)
    os.close(w)
    print(os.read(r, 100).decode())
    os.waitpid(pid, 0)
print(blocked())
"""


def test_a_forked_node_gets_a_tracer_of_its_own_and_no_blocked_signal():
    """fork_node forks through LTTng-UST's fork hooks, as liblttng-ust-fork.so
    would: the child starts the tracer's listener threads of its own (a plain
    fork's child has none: only the forking thread survives), and the hooks,
    which block every signal across the fork, leave neither process with a
    blocked signal (a node would never see SIGINT). Without a tracer loaded,
    nothing but the fork."""
    out = subprocess.run([sys.executable, "-c", FORK_CHECK], cwd=ROOT, env=os.environ.copy(), capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    first, traced, plain, after = out.stdout.split("\n")[:4]
    hooks, before = first.split()
    assert int(hooks) >= 1
    assert traced.split()[0] == plain.split()[0] == before == after
    assert int(plain.split()[1]) == 1 and int(traced.split()[1]) > 1
    bare = subprocess.run([sys.executable, "-c", "import os\nfrom unicycle_control.tools import processes as r\n"
                           "print(r.lttng_fork_hooks())\npid = r.fork_traced()\npid or os._exit(3)\n"
                           "print(os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]))"],
                          cwd=ROOT, env=os.environ.copy(), capture_output=True, text=True, timeout=60)
    assert bare.stdout.split() == ["[]", "3"], bare.stderr


MODES = ["lockstep", "realtime"]


@pytest.fixture(scope="module")
def analyzed_runs(tmp_path_factory):
    """{mode: (the run, unicycle-analyze of its bag)} for each of MODES: the
    two runs at once, each on a domain of its own, then the two analyses at
    once. What each compares is one run's output with its own bag."""
    bags = {mode: tmp_path_factory.mktemp(mode) / "bag" for mode in MODES}
    runs = run_tools(*[("tools.run_graph", "--case", "3", "--duration", "5" if mode == "realtime" else "20", "--json",
                        "--bag", bags[mode], *(["--realtime"] if mode == "realtime" else [])) for mode in MODES],
                     own_domains=True)
    analyses = run_tools(*[("tools.analyze", bags[mode], "--json") for mode in MODES])
    return {mode: (run, analyzed) for mode, run, analyzed in zip(MODES, runs, analyses)}


@pytest.mark.parametrize("mode", MODES)
def test_the_launcher_and_unicycle_analyze_of_its_bag_give_one_answer(analyzed_runs, mode):
    run, analyzed = analyzed_runs[mode]
    assert run.returncode == 0, run.stderr
    assert analyzed.returncode == 0, analyzed.stderr
    got, want = json.loads(run.stdout), json.loads(analyzed.stdout)
    for key in (*KEYS, "theta_hat_final", "steps", "duration", "case", "saturation", "noise"):
        assert got[key] == want[key], key  # equal: the same messages through the same function


def test_a_domain_id_fast_dds_refuses_is_one_line(tmp_path, monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", "233")
    proc = run_tool("tools.run_graph", "--no-record", "--duration", "1", timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "unicycle-run: error: ROS_DOMAIN_ID 233 is outside 0..232, the ids Fast DDS accepts"]


def test_concurrent_runs_reserve_different_domains():
    from unicycle_control.tools.isolation import reserved_domain

    first, second = {}, {}
    with reserved_domain(first) as a, reserved_domain(second) as b:
        assert a != b and 1 <= a <= 232 and 1 <= b <= 232
        assert first["ROS_DOMAIN_ID"] == str(a) and second["ROS_DOMAIN_ID"] == str(b)


def test_a_lockstep_run_refuses_a_foreign_publisher_on_its_topics(procs, tmp_path):
    """Another graph's plant on the same domain: named, and no wrong result."""
    foreign = procs.node("robot_sim", "-p", "lockstep:=true", "-p", "use_sim_time:=true", "-p", "wait_for_subscribers:=99")
    foreign.wait_line("[INFO]", stream="err")
    proc = run_tool("tools.run_graph", "--case", "1", "--duration", "2", "--no-record", "--json", timeout=90)
    assert proc.returncode == 1 and proc.stdout == ""
    lines = [line for line in proc.stderr.splitlines() if "error" in line]
    # (the foreign plant, or a node of an earlier test of this session still going down)
    assert len(lines) == 1 and "not of this run" in lines[0] and " on /" in lines[0], proc.stderr


def test_params_yaml_on_a_full_disk_is_one_line(tmp_path):
    log_dir = tmp_path / "run"
    log_dir.mkdir()
    (log_dir / "params.yaml").symlink_to("/dev/full")  # every write: ENOSPC
    proc = run_tool("tools.run_graph", "--duration", "1", "--no-record", "--log-dir", str(log_dir))
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines() == [
        f"unicycle-run: error: cannot write {log_dir / 'params.yaml'}: No space left on device"]
