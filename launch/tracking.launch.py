"""ros2 launch unicycle_control tracking.launch.py case:=3 saturation:=sinatan

The experiment of the seed paper as a ROS 2 graph, run as ``unicycle-run``
runs it: the nodes and remappings of ``unicycle_control.graph``, the
parameters of ``config/case<case>_<saturation>.yaml`` (or ``params_file:=``)
with the arguments on top, every node at once (each publishes nothing
before its own writers have matched the run's subscribers, the recorder's
among them: graph.run_parameters, nodes/gate.py; in real time the reference
starts once the plant has started stepping); when the plant has done its last
step the nodes are stopped one at a time (SIGINT; graph.stop_order), the recorder last (the bag complete),
and ``unicycle-analyze`` prints the indexes of the bag. The launch then ends
by itself, exit status 0 (1 when a node failed or an argument is bad: one
line naming the argument and the values it takes).

Everything but the launch actions is decided in
``unicycle_control.tools.launch_plan`` (tested without the launch packages).
``ros2 launch unicycle_control tracking.launch.py --show-args`` lists the
arguments.
"""
import os
import shutil
import signal
import tempfile

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, ExecuteProcess, LogInfo, OpaqueFunction, \
    RegisterEventHandler, SetEnvironmentVariable
from launch.event_handlers import OnProcessExit, OnProcessIO
from launch.events import matches_action
from launch.events.process import SignalProcess
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.substitutions import ExecutableInPackage

from unicycle_control import graph as G
from unicycle_control.graph import PLANT_STARTED
from unicycle_control.tools import launch_plan

PACKAGE = "unicycle_control"


class Run:
    """The launch actions of one :class:`launch_plan.Plan` and the event
    callbacks that move it on: the reference in real time, end, stop in
    order, summary."""

    def __init__(self, run, run_dir, params_file):
        self.run, self.run_dir = run, run_dir
        self.nodes = {spec.name: Node(package=PACKAGE, executable=spec.executable, name=spec.name,
                                      parameters=[str(params_file)], remappings=list(spec.remappings),
                                      output="screen")
                      for spec in run.nodes}
        self.recorder = self.nodes["bag_recorder"]
        self.graph = [n for name, n in self.nodes.items() if name != "bag_recorder"]
        self.summary = ExecuteProcess(
            cmd=[ExecutableInPackage(executable="unicycle-analyze", package=PACKAGE), *run.analyze_arguments()],
            name="unicycle-analyze", output="screen", output_format="{line}")
        self.names = {id(node): name for name, node in self.nodes.items()}
        self.plant_log = ""
        self.end_log = ""
        self.gate_open = False
        self.ending = False
        self.running = {name for name in self.nodes if name != "bag_recorder"}
        self.to_stop = G.stop_order(list(self.nodes.values()))  # one at a time (graph.stop_order says why)

    def actions(self):
        """Everything to do now: the nodes (real time: but the reference), the handlers."""
        gated = self.nodes[self.run.gated.name] if self.run.gated else None
        handlers = [
            OnProcessIO(target_action=self.nodes[self.run.end_node], on_stdout=self.on_end_node_output,
                        on_stderr=self.on_end_node_output),
            OnProcessExit(target_action=self.recorder, on_exit=self.on_recorder_exit),
            OnProcessExit(target_action=self.summary, on_exit=self.on_summary_exit),
        ] + [OnProcessExit(target_action=n, on_exit=self.on_node_exit) for n in self.graph]
        if gated is not None:
            plant = self.nodes["robot_sim"]
            handlers.append(OnProcessIO(target_action=plant, on_stdout=self.on_plant_output,
                                        on_stderr=self.on_plant_output))
        return [RegisterEventHandler(h) for h in handlers] + [n for n in self.nodes.values() if n is not gated]

    def on_plant_output(self, event):
        """Real time: start the reference once the plant started stepping."""
        if self.gate_open:
            return None
        self.plant_log = self.plant_log[-200:] + event.text.decode(errors="replace")  # a line may come in pieces
        if PLANT_STARTED not in self.plant_log:
            return None
        self.gate_open = True
        return [LogInfo(msg=f"the plant started: starting {self.run.gated.name}"), self.nodes[self.run.gated.name]]

    def on_end_node_output(self, event):
        """The experiment is over: stop the nodes, one at a time (the next once the one before has gone)."""
        if self.ending:
            return None
        self.end_log = self.end_log[-200:] + event.text.decode(errors="replace")  # a line may come in pieces
        if self.run.end_line not in self.end_log:
            return None
        self.ending = True
        return self.stop_next()

    def stop_next(self):
        """SIGINT to the next node of graph.stop_order (the recorder last: it closes the bag)."""
        node = self.to_stop.pop(0)
        return [EmitEvent(event=SignalProcess(signal_number=signal.SIGINT, process_matcher=matches_action(node)))]

    def on_node_exit(self, event, context):
        """A node has stopped: the next one, and after the last the recorder."""
        if context.is_shutdown:
            return None
        name = self.names[id(event.action)]
        if event.returncode != 0 or not self.ending:
            raise RuntimeError(f"{name} exited with status {event.returncode} before the end of the experiment")
        self.running.discard(name)
        return self.stop_next()

    def on_recorder_exit(self, event, context):
        """The bag is closed: its params.yaml, then the summary (after
        Ctrl-C: the params.yaml only, the bag holds the run until then)."""
        if self.run.bag.is_dir():
            shutil.copyfile(self.run_dir + "/params.yaml", self.run.bag / "params.yaml")
        if context.is_shutdown:
            shutil.rmtree(self.run_dir, ignore_errors=True)
            return None
        if event.returncode != 0 or self.running:
            raise RuntimeError(f"bag_recorder exited with status {event.returncode} before the end of the experiment")
        said = [LogInfo(msg=f"recorded {self.run.bag}")] if self.run.keep_bag else []
        return said + [self.summary]

    def on_summary_exit(self, event, context):
        """The end: remove this run's directory (its params.yaml is in the
        bag now; the bag itself when it is not kept)."""
        shutil.rmtree(self.run_dir, ignore_errors=True)
        if event.returncode != 0 and not context.is_shutdown:
            raise RuntimeError(f"unicycle-analyze {self.run.bag} exited with status {event.returncode}")
        return None


def _experiment(context):
    values = {arg.name: LaunchConfiguration(arg.name).perform(context) for arg in launch_plan.ARGUMENTS}
    run_dir = tempfile.mkdtemp(prefix="unicycle-launch-")
    try:
        run = launch_plan.plan(values, get_package_share_directory(PACKAGE), run_dir)
    except launch_plan.LaunchArgumentError:
        shutil.rmtree(run_dir, ignore_errors=True)
        raise
    params_file = launch_plan.write_params(run, run_dir)
    return [LogInfo(msg=f"case {run.case}, {'real time' if run.realtime else 'lockstep'}; parameters {params_file}")] \
        + Run(run, run_dir, params_file).actions()


def generate_launch_description():
    return LaunchDescription(
        [DeclareLaunchArgument(arg.name, default_value=arg.default, description=f"{arg.description} ({arg.allowed})")
         for arg in launch_plan.ARGUMENTS]
        + [SetEnvironmentVariable(name, value)
           for name, value in launch_plan.middleware_variables(os.environ, local=True).items()]
        + [OpaqueFunction(function=_experiment)])
