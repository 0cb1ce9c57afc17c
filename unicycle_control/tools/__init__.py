"""The command-line tools (one module per command; the shared options and
output in :mod:`.options`):

* :mod:`.simulate` — ``unicycle-sim``: the experiment offline (numpy core);
* :mod:`.run_graph` — ``unicycle-run``: the experiment as the ROS graph;
* :mod:`.analyze` — ``unicycle-analyze``: indexes and figures from bags;
* :mod:`.generate_configs` — writes ``config/*.yaml`` from the parameter table;
* :mod:`.docs_tables` — the parameter tables of docs/real_robot.md, in Markdown;
* :mod:`.sweep` — ``unicycle-sweep``: many runs (grid, random, Monte Carlo) on Dask,
  with :mod:`.plan` (the ``--set`` syntax), :mod:`.batch` (runs into vectorised
  batches) and :mod:`.cluster` (the Dask client, tasks, progress);
* :mod:`.tune` — ``unicycle-tune``: the gains searched with Optuna on the same batches;
* :mod:`.study` — ``docs/saturation_study.md``: sin(arctan) against tanh over the gain space;
* :mod:`.tuning` — ``docs/tuning.md``: Case III tuned within the plant's limits (with
  :mod:`.study`, the settings checksum, base parameters and statistics of :mod:`.pages`);
* :mod:`.identify` — ``unicycle-identify``: theta of a robot from bags of an excitation run.
"""
