"""Batches on Dask: a local cluster by default, a user's cluster by address.

    with open_client(None, workers=2) as client:        # distributed.LocalCluster, processes
        results = run_tasks(client, tasks)
    with open_client("tcp://host:8786") as client: ...  # `dask scheduler` + `dask worker`s

On a user's cluster every worker needs this package installed (the same
version: the tasks are this module's functions). Results come back in task
order whatever order the workers finish in; a progress line goes to stderr.
"""
from __future__ import annotations

import contextlib
import logging
import os
from typing import TYPE_CHECKING, Callable, Iterator, Sequence

import numpy as np

from ..extras import require
from .batch import Task, run_task
from .progress import Progress

if TYPE_CHECKING:  # imported where the client is made (dask is slow to import)
    import distributed


class ClusterError(RuntimeError):
    """The scheduler cannot be reached or a task failed (message is one line)."""


@contextlib.contextmanager
def open_client(scheduler: str | None = None, *, workers: int | None = None) -> Iterator[distributed.Client]:
    """A ``distributed.Client``: to ``scheduler`` (``tcp://HOST:PORT``) or to
    a new LocalCluster of ``workers`` processes (default: one per core), one
    thread each (the batch is single-threaded numpy), its HTTP server on a free
    port of 127.0.0.1."""
    distributed = require("distributed")
    Client, LocalCluster = distributed.Client, distributed.LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout="5s")
        except (OSError, TimeoutError) as exc:
            raise ClusterError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        with client:
            yield client
        return
    count = workers or os.cpu_count() or 1
    with LocalCluster(n_workers=count, threads_per_worker=1, processes=True, dashboard_address="127.0.0.1:0",
                      silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        yield client


def run_tasks(client, tasks: Sequence[Task], *, progress: bool = True,
              fn: Callable[[Task], dict[str, np.ndarray]] = run_task) -> list[dict[str, np.ndarray]]:
    """``fn(task)`` for every task on the cluster; the results in task order."""
    as_completed = require("distributed").as_completed

    bar = Progress(len(tasks), sum(t.count for t in tasks), enabled=progress)
    bar.update(0, 0)
    # One submit per task: a single graph of all tasks (client.map) may be
    # tens of MB, which distributed warns about; tasks are few (run cost >> 1 ms).
    futures = [client.submit(fn, task, pure=False) for task in tasks]
    index = {f.key: i for i, f in enumerate(futures)}
    results: list[dict[str, np.ndarray] | None] = [None] * len(tasks)
    runs_done = 0
    try:
        for done, future in enumerate(as_completed(futures), start=1):
            i = index[future.key]
            try:
                results[i] = future.result()
            except Exception as exc:  # a worker's exception, re-raised here
                raise ClusterError(f"batch {i} failed on the cluster: {type(exc).__name__}: {exc}") from None
            runs_done += tasks[i].count
            bar.update(done, runs_done)
    finally:
        client.cancel(futures)
    return results  # type: ignore[return-value]


def concat(results: Sequence[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """The per-batch results joined into per-run arrays (sweep order)."""
    if not results:
        return {}
    return {key: np.concatenate([r[key] for r in results]) for key in results[0]}
