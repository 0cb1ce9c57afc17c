"""What ``unicycle-run`` does after the last step (:mod:`.run_graph`):
stop the nodes one at a time (middleware item 1), overlapped with the
indexes, computed from what the monitor received as unicycle-analyze
computes them from the bag, and search the domain once more for a publisher
not of the run."""
from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..graph import run_topics, stop_order
from ..nodes.middleware import FOREIGN_SETTLE
from .one_process import processes
from .processes import STOP_TIMEOUT, stop_child

if TYPE_CHECKING:
    from .monitor import Monitor
    from .run_graph import Run


def stop_graph(run: Run, timeout: float = STOP_TIMEOUT) -> list[int | None]:
    """Stop every process one at a time, in :func:`~unicycle_control.graph.stop_order`
    of its nodes (the reverse of the start: the lockstep chain's process at
    its plant, first; the recorder last): SIGINT, then wait until it has
    gone (:func:`stop_child`). Returns the exit statuses of the nodes in
    start order (a process's for each of its nodes)."""
    codes = {id(c.proc): stop_child(c, timeout) for c in processes(stop_order(run.children))}
    return [codes[id(c.proc)] for c in run.children]


def prepare_summary() -> threading.Thread:
    """Import what :func:`summarize` needs and make the decoders of the
    message types it reads (analysis.bag.load_decoders), on a thread of its
    own while the run goes, once every node process has started (no fork or
    exec follows): in
    lockstep the run's chain of nodes keeps about one core busy, and this
    work is then not left for after the last step. Returns the thread
    (a daemon: nothing waits for it; a summary that comes first takes the
    import lock after it)."""
    def load() -> None:
        from ..analysis.bag import load_decoders

        load_decoders()

    thread = threading.Thread(target=load, name="prepare-summary", daemon=True)
    thread.start()
    return thread


def stop_while_summarizing(run: Run, monitor: Monitor) -> list[int | None]:
    """:func:`stop_graph` on a thread of its own while this one computes the
    indexes into ``run.summary`` (:func:`summarize`): the monitor holds all
    they need once the run is over, and the stop is mostly waiting, so the
    two overlap. The exit statuses, as stop_graph's."""
    from ..analysis.bag import BagError

    codes: list[int | None] = []
    stopper = threading.Thread(target=lambda: codes.extend(stop_graph(run)), name="stop", daemon=True)
    stopper.start()
    try:
        run.summary = summarize(monitor, run)
    except BagError as exc:
        run.summary = exc
    finally:
        stopper.join()
    return codes


def last_foreign_check(run: Run, monitor: Monitor) -> str | None:
    """Lockstep, after the nodes have stopped: a publisher on the run's
    topics now is foreign (its description, else None); then the monitor is
    closed. The run's own endpoints are waited out first (Monitor.wait_departed's
    wait). Where a foreign participant could have been on the domain before
    the run (``run.foreign_before``, middleware item 6), the search waits
    until the monitor has been up FOREIGN_SETTLE, so that it is found also
    when a short run is over before; done after the stop, so that this wait
    overlaps the stop and the summary. A stop signal cuts the wait short (no
    verdict)."""
    try:
        if run.realtime:
            return None
        monitor.wait_departed(run_topics(run.case))
        settle = FOREIGN_SETTLE if run.foreign_before else 0.0
        while time.monotonic() - monitor.t_created < settle and run.signals.signum is None:
            monitor.spin(0.01)
        if run.signals.signum is not None:
            return None
        foreign = monitor.foreign_publisher(set(), final=True)  # none of the run's nodes is left: any publisher is foreign
        return None if foreign is None else (
            f"a publisher not of this run is on its topics: {foreign} "
            f"(another graph on ROS_DOMAIN_ID {run.env['ROS_DOMAIN_ID']}?); a lockstep run would mix with it")
    finally:
        monitor.close()


def summarize(monitor: Monitor, run: Run) -> dict[str, Any]:
    """The indexes of the run, computed from what this process received as
    ``unicycle-analyze`` computes them from the run's bag (one function:
    :func:`~unicycle_control.analysis.bag.analyze_topics`; the monitor
    subscribes every topic it reads, reliable and deep, as the recorder
    does)."""
    from ..analysis.bag import analyze_topics

    result = analyze_topics(monitor.topics, run.params, path=Path("unicycle-run"))
    out = {k: v for k, v in result.summary.items() if k not in ("bag", "source", "period")}
    out["mode"] = "realtime" if run.realtime else "lockstep"
    return out
