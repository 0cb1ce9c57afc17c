"""The command-line tools (one module per command; the shared options and
output in :mod:`.options`):

* :mod:`.simulate` — ``unicycle-sim``: the experiment offline (numpy core);
* :mod:`.run_graph` — ``unicycle-run``: the experiment as the ROS graph;
* :mod:`.analyze` — ``unicycle-analyze``: indexes and figures from bags;
* :mod:`.generate_configs` — writes ``config/*.yaml`` from the parameter table;
* :mod:`.docs_tables` — the parameter tables of the README, in Markdown.
"""
