"""Runs grouped into vectorised batches, and one batch evaluated.

A sweep's runs differ in some parameters. Those the core's batch takes per
run (:data:`PER_RUN`: gains, theta, theta_hat0, gamma, sigma, noise seed)
become arrays; runs that agree on every other parameter (the *structure*:
case, period, duration, trajectory, saturation, ...) share one batch. Each
group is cut into chunks of at most ``batch_size`` runs, in run order; the
chunks depend only on the runs and ``batch_size``, never on how many workers
take them, so a run's numbers are the same on one worker or twenty.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, replace
from typing import Any, Sequence

import numpy as np

from ..core.simulation import Experiment, simulate, simulate_batch
from .plan import Params, Run

#: Per-run inputs of the batch: name -> (node, parameter).
PER_RUN: dict[str, tuple[str, str]] = {
    "kx": ("kinematic_controller", "kx"),
    "ky": ("kinematic_controller", "ky"),
    "lx": ("kinematic_controller", "lx"),
    "ly": ("kinematic_controller", "ly"),
    "ku": ("dynamic_compensator", "ku"),
    "kw": ("dynamic_compensator", "kw"),
    "lu": ("dynamic_compensator", "lu"),
    "lw": ("dynamic_compensator", "lw"),
    "theta_hat0": ("dynamic_compensator", "theta_hat0"),
    "gamma": ("dynamic_compensator", "gamma"),
    "sigma": ("dynamic_compensator", "gamma_sigma"),
    "theta": ("robot_sim", "theta"),
    "seeds": ("robot_sim", "noise_seed"),
}

#: Per-run outputs: the indexes, then the final estimate (N, 6).
RESULT_KEYS = ("iae", "ise", "itae", "itse", "energy", "iae_before_adaptation", "iae_after_adaptation")


@dataclass(frozen=True)
class Task:
    """One batch: the shared structure and the per-run arrays (N rows each)."""

    case: int
    structure: Params  # node parameters, per-run entries as in the first run
    per_run: dict[str, np.ndarray]
    first: int  # index of the batch's first run in the sweep

    @property
    def count(self) -> int:
        return len(self.per_run["seeds"])


def _structure_key(params: Params) -> str:
    """JSON of a point's parameters without the per-run entries."""
    rest = {node: {k: v for k, v in values.items() if (node, k) not in PER_RUN.values()} for node, values in params.items()}
    return json.dumps(rest, sort_keys=True)


def make_tasks(case: int, runs: Sequence[Run], batch_size: int) -> list[Task]:
    """The batches of ``runs`` (module docstring), in run order."""
    if batch_size < 1:
        raise ValueError(f"batch size must be >= 1, got {batch_size}")
    keys: dict[int, str] = {}  # per point (runs of a point share their params)

    def key(run: Run) -> str:
        if run.point not in keys:
            keys[run.point] = _structure_key(run.params)
        return keys[run.point]

    tasks: list[Task] = []
    start = 0
    while start < len(runs):
        stop = start + 1
        while stop < len(runs) and stop - start < batch_size and key(runs[stop]) == key(runs[start]):
            stop += 1
        chunk = runs[start:stop]
        per_run = {name: np.array([run.params[node][param] for run in chunk], dtype=float)
                   for name, (node, param) in PER_RUN.items() if name != "seeds"}
        per_run["seeds"] = np.array([run.seed for run in chunk], dtype=np.int64)
        tasks.append(Task(case, chunk[0].full_params(), per_run, start))
        start = stop
    return tasks


def run_task(task: Task) -> dict[str, np.ndarray]:
    """Evaluate one batch (on a Dask worker): per-run arrays of RESULT_KEYS and theta_hat_final."""
    exp = Experiment.from_params(task.case, task.structure)
    return evaluate_batch(exp, task.per_run)


def _with_values(exp: Experiment, values: dict[str, Any]) -> Experiment:
    """``exp`` with the scalar per-run values of one run (not the seed)."""
    kin = replace(exp.kinematic, **{k: float(values[k]) for k in ("kx", "ky", "lx", "ly")})
    comp = replace(exp.compensator, **{k: float(values[k]) for k in ("ku", "kw", "lu", "lw")},
                   gamma=tuple(values["gamma"]), gamma_sigma=tuple(values["sigma"]))
    robot = replace(exp.robot, theta=tuple(values["theta"]))
    return replace(exp, kinematic=kin, compensator=comp, robot=robot, theta_hat0=tuple(values["theta_hat0"]))


def evaluate_batch(exp: Experiment, per_run: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Indexes of N runs of ``exp``, run i with the i-th row of every entry of
    ``per_run`` (the keys of :data:`PER_RUN`); each run equals
    ``simulate(exp)`` with those values (to rounding, 1e-9 relative).

    Today's ``simulate_batch`` takes only seeds and theta per run, so the
    runs are grouped by their other values (one batch per group); Case I
    and the physics plant (not batched) run one by one.
    """
    count = len(per_run["seeds"])
    out = {key: np.empty(count) for key in RESULT_KEYS}
    out["theta_hat_final"] = np.empty((count, 6))
    scalar_keys = [k for k in PER_RUN if k not in ("seeds", "theta")]
    groups: dict[bytes, list[int]] = {}
    for i in range(count):
        groups.setdefault(b"".join(np.asarray(per_run[k][i], dtype=float).tobytes() for k in scalar_keys), []).append(i)
    for rows in groups.values():
        values = {k: per_run[k][rows[0]] for k in PER_RUN}
        group_exp = _with_values(exp, values)
        seeds = [int(s) for s in per_run["seeds"][rows]]
        if exp.case == 1 or exp.model == "physics":
            for i, seed in zip(rows, seeds):
                result = simulate(replace(_with_values(exp, {k: per_run[k][i] for k in PER_RUN}), noise_seed=seed))
                for key in RESULT_KEYS:
                    out[key][i] = result.indexes[key]
                out["theta_hat_final"][i] = result.theta_hat_final
            continue
        batch = simulate_batch(group_exp, seeds=seeds, overrides={"theta": per_run["theta"][rows]})
        for key in RESULT_KEYS:
            out[key][rows] = batch.indexes[key]
        out["theta_hat_final"][rows] = batch.theta_hat_final
    return out


def summaries(case: int, runs: Sequence[Run], results: dict[str, np.ndarray]) -> list[dict[str, Any]]:
    """One ``unicycle-sim --json`` object per run, plus its ``seed`` and the
    values ``--set`` chose (``set``)."""
    out = []
    for i, run in enumerate(runs):
        sim = run.params["robot_sim"]
        entry: dict[str, Any] = {key: float(results[key][i]) for key in RESULT_KEYS}
        entry["theta_hat_final"] = [float(v) for v in results["theta_hat_final"][i]]
        for key in results:
            if key not in entry:
                entry[key] = float(results[key][i])
        entry.update(case=case, saturation=run.params["kinematic_controller"]["saturation"], noise=sim["noise"],
                     duration=sim["duration"], steps=int(round(sim["duration"] / sim["period"])),
                     seed=run.seed, set=dict(run.values))
        out.append(entry)
    return out
