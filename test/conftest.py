"""Shared fixtures: DDS isolation for every test process and its children,
the session's temporary files, the node processes a test starts (``procs``)
and an rclpy Context of its own (``rclpy_context``) with nodes made in it
(``make_node``).

Each test session reserves its own ROS_DOMAIN_ID (unless the user set one)
with domain_coordinator, as unicycle-run does, and holds it until the
session ends; so does each pytest-xdist worker process of a session
(scripts/run-tests runs two). Discovery stays on localhost. So concurrent
test sessions, their workers and runs on one machine never share a domain.
The nodes run with unicycle-run's middleware settings (nodes/middleware.py,
middleware_environment): the package's Fast DDS profile, UDPv4 only,
unless the user chose transports, a discovery range or a profile of their
own. Without the shared-memory transport a node that a test kills leaves no
files in /dev/shm; the session checks that (``_no_middleware_leftovers``).

What the tools make with ``tempfile`` (unicycle-run's log directories
without ``--log-dir``, the launch file's run directories, dask's scratch
space) goes to pytest's temporary directory of the session (of the worker
process under pytest-xdist), not /tmp:
TMPDIR for the children, ``tempfile.tempdir`` for this process; so do the
ROS log files of every node (ROS_LOG_DIR, not ~/.ros/log)."""
from __future__ import annotations

import importlib.util
import os
import tempfile

import pytest

from unicycle_control.nodes.middleware import middleware_environment

#: The domain id a test process reserved for itself. A process that inherits
#: it with ROS_DOMAIN_ID unchanged (a pytest-xdist worker, started by the
#: session's controller process) reserves one of its own: the workers run
#: tests at once, and each test's graph must be alone on its domain.
OWN_DOMAIN = "UNICYCLE_TEST_OWN_DOMAIN"
_reservation = None
if OWN_DOMAIN in os.environ and os.environ.get("ROS_DOMAIN_ID") == os.environ[OWN_DOMAIN]:
    del os.environ["ROS_DOMAIN_ID"]
if "ROS_DOMAIN_ID" not in os.environ:
    if importlib.util.find_spec("domain_coordinator") is None:  # a ROS install without it: unchecked
        import random

        os.environ["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 232))
    else:
        from unicycle_control.tools.isolation import reserved_domain

        _reservation = reserved_domain(os.environ)
        _reservation.__enter__()  # released when the session's process ends
    os.environ[OWN_DOMAIN] = os.environ["ROS_DOMAIN_ID"]
middleware_environment(os.environ)
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session", autouse=True)
def _session_tmpdir(tmp_path_factory):
    """The session's temporary directory, ``<basetemp>/tmp`` (pytest keeps
    the last three sessions' and removes older ones)."""
    path = str(tmp_path_factory.mktemp("tmp", numbered=False))
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("TMPDIR", path)
        patch.setattr(tempfile, "tempdir", path)
        patch.setenv("ROS_LOG_DIR", os.path.join(path, "ros_log"))
        yield path


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    import sys

    if "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close("all")


@pytest.fixture
def procs():
    """The processes a test starts (helpers.procs.Processes): each stopped
    (SIGINT, then SIGKILL of its process group) and reaped at teardown."""
    from helpers.procs import Processes

    processes = Processes()
    yield processes
    processes.cleanup()


@pytest.fixture
def rclpy_context():
    """An rclpy Context of the test's own (helpers.live.own_context), shut
    down at teardown; nodes made in it are the test's to destroy first."""
    from helpers.live import own_context

    with own_context() as context:
        yield context


@pytest.fixture
def make_node(rclpy_context):
    """``make_node(NodeClass, **parameters)``: a node of the test's own
    Context (``rclpy_context``), the parameters as overrides, not spun (the
    test calls into it); each destroyed at teardown, before the Context."""
    from rclpy.parameter import Parameter

    made = []

    def factory(node_class, **overrides):
        node = node_class(context=rclpy_context,
                          parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        made.append(node)
        return node

    yield factory
    for node in made:
        node.destroy_node()


# -- markers (setup.cfg) ------------------------------------------------------------
#: Modules whose tests start DDS participants or ROS node processes (unicycle-run, ros2
#: launch, colcon's install space): marked ``ros``; so is a test of another module that
#: takes one of :data:`ROS_FIXTURES` or carries the marker itself.
ROS_MODULES = frozenset({
    "test_bag_lockstep", "test_bag_player", "test_bag_recorder", "test_bag_signals", "test_colcon", "test_graph",
    "test_nodes_lockstep", "test_nodes_output", "test_nodes_parameters", "test_nodes_shutdown", "test_path_topic",
    "test_laws_graph", "test_physics_graph", "test_real_robot_compensator", "test_real_robot_kinematic", "test_real_robot_reference",
    "test_real_robot_robots", "test_real_robot_two_hosts", "test_reference_paths_in_process", "test_run_graph",
    "test_start_gate", "test_view_graph",
})
#: Fixtures that make DDS participants in the test process.
ROS_FIXTURES = frozenset({"rclpy_context", "make_node", "probe", "ros_node"})
#: Tests of 10 s or more under load, or of 1.5 s of CPU or more (the test's process and its
#: children; one core is about that much wall time when idle), by module: marked ``slow``.
#: One list here, so that the modules need not carry it (test_markers.py checks the names).
SLOW = {
    "test_bag_analysis": {"test_several_bags_give_one_table_and_overlay_plots",
                          "test_plots_of_one_bag_are_the_papers_figures",
                          "test_bad_input_gets_one_line_naming_what_is_wrong"},
    "test_core_identification": {"test_a_measurement_delay_is_estimated_and_taken_out"},
    "test_core_is_pure": {"test_core_runs_without_rclpy_or_matplotlib"},
    "test_core_physics_family": {"test_a_family_base_refused_as_too_short_identifies_at_the_length_the_refusal_asks"},
    "test_core_path": {"test_unicycle_sim_runs_a_waypoints_file_and_refuses_a_bad_one"},
    "test_docs": {"test_every_long_option_of_a_tool_in_the_docs_is_in_its_help"},
    "test_bag_signals": {"test_a_signal_at_any_moment_loses_nothing_received_before_it",
                         "test_after_sigkill_reindex_recovers_all_but_the_last_second",
                         "test_a_full_disk_is_one_line_and_the_partial_bag_reindexes"},
    "test_colcon": {"test_executables_are_installed_where_ros2_run_looks",
                    "test_ament_index_marker_and_package_xml_are_installed",
                    "test_config_and_launch_files_are_installed_in_share",
                    "test_installed_unicycle_sim_runs_from_the_install_space"},  # one colcon build for the module
    "test_core_simulation": {"test_indexes_at_few_substeps_are_close_to_100_rk4_substeps"},
    "test_graph": {"test_lockstep_case3_with_noise_reproduces_the_offline_simulation_and_adaptation_helps",
                   "test_realtime_run_tracks_the_reference",
                   "test_sigint_to_the_launcher_stops_every_node_and_leaves_no_orphans"},
    "test_identify_cli": {"test_json_out_and_plots", "test_a_run_recorded_by_unicycle_run_identifies_as_offline"},
    "test_laws_graph": {"test_lockstep_run_of_each_law_equals_its_offline_run",
                        "test_each_law_drives_the_simulated_and_the_physics_base_in_real_time"},
    "test_path_topic": {"test_a_path_replaced_mid_run_is_followed_without_a_jump_and_a_path_in_another_frame_stops"},
    "test_physics_graph": {"test_lockstep_graph_on_the_physics_plant_equals_the_offline_run"},
    "test_real_robot_kinematic": {"test_the_real_time_loop_runs_at_100_hz"},
    "test_real_robot_robots": {"test_live_realtime_graph_on_a_wheelchair_like_robot_with_noise_stays_within_limits_and_bounded"},
    "test_results": {"test_results_module_writes_the_report_and_its_figures",
                     "test_checked_in_results_are_what_the_module_computes",
                     "test_no_figure_of_the_results_is_near_instability"},
    "test_run_graph": {"test_the_launcher_and_unicycle_analyze_of_its_bag_give_one_answer",
                       "test_a_signal_to_a_background_run_stops_every_node_and_completes_the_bag",
                       "test_sigkill_of_the_launcher_stops_its_nodes_and_the_recorder_closes_the_bag",
                       "test_a_lockstep_run_refuses_a_foreign_publisher_on_its_topics",
                       "test_the_lockstep_chain_is_one_process_that_stops_when_the_launcher_is_killed",
                       "test_a_signal_to_a_lockstep_run_stops_the_chain_then_the_recorder_and_loses_no_step"},
    "test_sim_cli": {"test_out_writes_csv_and_pngs"},
    "test_start_gate": {"test_quick_lockstep_runs_without_a_margin_each_have_every_message_in_their_bag",
                        "test_a_foreign_subscriber_neither_stalls_a_lockstep_run_nor_takes_its_messages"},
    "test_tools_study": {"test_the_tuned_gains_of_the_doc_give_its_held_out_figures",
                         "test_some_cells_of_the_doc_are_what_the_code_computes"},
    "test_tools_compare": {"test_the_pages_numbers_are_what_the_code_computes",
                           "test_json_is_one_object_per_cell_and_no_progress_off_a_terminal"},
    "test_tools_sweep": {"test_two_dask_workers_give_exactly_what_one_local_worker_gives",
                         "test_each_run_equals_unicycle_sim_with_the_same_options_and_seed"},
    "test_tools_tune": {"test_tune_smoke_writes_a_params_file_that_reproduces_its_held_out_figures"},
    "test_view_graph": {"test_a_foxglove_client_gets_markers_paths_and_odometry_of_every_step_in_order"},  # the module's runs
    "test_tools_tuning": {"test_the_phases_of_the_published_and_the_best_gains_are_what_the_code_computes",
                          "test_the_gains_at_the_published_share_give_the_doc_held_out_figures"},
}


def pytest_collection_modifyitems(items):
    # The modules with slow tests first, each module's tests in their order:
    # pytest-xdist hands the modules to its processes in this order, one at
    # a time to whichever is free, so the quick ones at the end fill in the
    # gaps and neither process is left with a long one after the other ends.
    items.sort(key=lambda item: item.path.stem not in SLOW)
    for item in items:
        module = item.path.stem
        if module in ROS_MODULES or ROS_FIXTURES & set(item.fixturenames):
            item.add_marker(pytest.mark.ros)
        if getattr(item, "originalname", item.name) in SLOW.get(module, ()):
            item.add_marker(pytest.mark.slow)


# -- middleware leftovers -----------------------------------------------------------
_shm_before: set[str] = set()


def pytest_sessionstart(session):
    """The Fast DDS files in /dev/shm before the session's first test (in the
    pytest-xdist controller: before it starts its workers), for the summary."""
    from helpers.shm import fastdds_shm_files

    _shm_before.update(fastdds_shm_files())


@pytest.fixture(scope="session", autouse=True)
def _no_middleware_leftovers():
    """The session leaves no Fast DDS file in /dev/shm: a node the suite
    kills (SIGKILL) would leave its shared-memory segments there, were they
    used. At the end, every Fast DDS file that appeared during the session
    and that no live process holds is a leftover; the session fails if one
    is of its own domain (its port files; other sessions on this machine
    make files too, and those of a participant's own segment do not say
    whose it was). Each pytest-xdist worker checks its own domain so."""
    from helpers.shm import SHM_DIR, domain_port_files, fastdds_shm_files, held_shm_files

    before = fastdds_shm_files()
    yield
    new = fastdds_shm_files() - before
    left = new - held_shm_files() if new else set()
    ours = domain_port_files(left, int(os.environ["ROS_DOMAIN_ID"]))
    assert not ours, f"Fast DDS shared-memory files of this session's domain left in {SHM_DIR}: {sorted(ours)}"


def pytest_terminal_summary(terminalreporter):
    """The counts of Fast DDS files in /dev/shm at the start and the end of
    the whole session (all its workers), and how many new ones no live
    process holds (of any session on the machine)."""
    from helpers.shm import fastdds_shm_files, held_shm_files

    after = fastdds_shm_files()
    new = after - _shm_before
    left = new - held_shm_files() if new else set()
    terminalreporter.write_line(
        f"Fast DDS files in /dev/shm: {len(_shm_before)} at the start, {len(after)} at the end; "
        f"{len(left)} new that no live process holds")
