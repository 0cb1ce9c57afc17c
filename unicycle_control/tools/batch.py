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

from ..core.limits import LIMIT_NAMES
from ..core.metrics import INDEX_KEYS
from ..core.simulation import BATCH_GAINS, Experiment, simulate, simulate_batch
from .plan import Params, Run

#: The batch's per-run gains (:data:`~..core.simulation.BATCH_GAINS`): name -> (node, parameter).
GAINS: dict[str, tuple[str, str]] = {
    name: (node, name)
    for group, node in (("kinematic", "kinematic_controller"), ("compensator", "dynamic_compensator"))
    for name in BATCH_GAINS[group]}

#: Per-run inputs of the batch: name -> (node, parameter).
PER_RUN: dict[str, tuple[str, str]] = {
    **GAINS,
    "theta_hat0": ("dynamic_compensator", "theta_hat0"),
    "gamma": ("dynamic_compensator", "gamma"),
    "gamma_sigma": ("dynamic_compensator", "gamma_sigma"),
    "theta": ("robot_sim", "theta"),
    "seeds": ("robot_sim", "noise_seed"),
}

#: Per-run outputs: the indexes; besides them ``theta_hat_final`` (N, 6) and,
#: for each limit of the plant, ``limited_<name>``: the share of steps it bound.
RESULT_KEYS = INDEX_KEYS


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


def structure_key(params: Params) -> str:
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
            keys[run.point] = structure_key(run.params)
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
    """``exp`` with the per-run values of one run."""
    kin = replace(exp.kinematic, **{k: float(values[k]) for k in ("kx", "ky", "lx", "ly")})
    comp = replace(exp.compensator, **{k: float(values[k]) for k in ("ku", "kw", "lu", "lw")},
                   gamma=tuple(values["gamma"]), gamma_sigma=tuple(values["gamma_sigma"]))
    robot = replace(exp.robot, theta=tuple(values["theta"]))
    return replace(exp, kinematic=kin, compensator=comp, robot=robot, theta_hat0=tuple(values["theta_hat0"]),
                   noise_seed=int(values["seeds"]))


def evaluate_batch(exp: Experiment, per_run: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Indexes of N runs of ``exp``, run i with the i-th row of every entry of
    ``per_run`` (the keys of :data:`PER_RUN`): one ``simulate_batch`` call;
    each run equals ``simulate(exp)`` with those values (to rounding, 1e-9
    relative). Case I, the physics plant and pure_pursuit (not batched) run one by one.
    """
    count = len(per_run["seeds"])
    if exp.case != 1 and exp.model != "physics" and exp.law != "pure_pursuit":
        overrides = {k: v for k, v in per_run.items() if k != "seeds"}
        batch = simulate_batch(exp, seeds=[int(s) for s in per_run["seeds"]], overrides=overrides)
        out = {key: np.asarray(batch.indexes[key], dtype=float) for key in RESULT_KEYS}
        out["theta_hat_final"] = np.asarray(batch.theta_hat_final, dtype=float)
        out.update({f"limited_{k}": np.asarray(v, dtype=float) for k, v in (batch.limited or {}).items()})
        return out
    results = [simulate(_with_values(exp, {k: v[i] for k, v in per_run.items()})) for i in range(count)]
    out = {key: np.array([r.indexes[key] for r in results]) for key in RESULT_KEYS}
    out["theta_hat_final"] = np.array([r.theta_hat_final for r in results], dtype=float).reshape(count, 6)
    for name in LIMIT_NAMES:
        if all(name in r.limited for r in results):
            out[f"limited_{name}"] = np.array([r.limited[name] for r in results])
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
