"""The parameters of every node, in one place (no rclpy here).

Each node declares exactly the parameters listed for it, with the
description, unit and range given here; ``unicycle-sim --params`` validates a
parameters YAML against the same table; the parameter tables of
docs/real_robot.md are generated from it. Names follow the paper's symbols where it has one.

A parameters file is the standard ROS 2 format::

    kinematic_controller:
      ros__parameters:
        kx: 0.1
    /**:
      ros__parameters:
        period: 0.1          # applies to every node that has the parameter
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from .core.compensator import DEFAULT_GAMMA, DEFAULT_GAMMA_SIGMA, DEFAULT_THETA_HAT0, ESTIMATE_ENVELOPE, THETA_SOURCES
from .core.laws import LAWS
from .core.model import PIONEER_3DX_THETA
from .core.noise import DEFAULT_STD_UW, DEFAULT_STD_XY
from .core.physics import PRESETS as _PHYSICS_PRESETS
from .core.saturation import SATURATIONS
from .core.trajectory import TRAJECTORIES

PHYSICS_PRESETS = tuple(_PHYSICS_PRESETS)

#: Parameters every ROS node has and that a file may set for any node.
ROS_BUILTIN = ("use_sim_time", "start_type_description_service")


class ParamError(ValueError):
    """A parameter value or a parameters file is invalid (message is one line)."""


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter: name, default (its type), unit, range, description."""

    name: str
    default: Any
    description: str
    unit: str = ""
    min: float | None = None
    max: float | None = None
    min_exclusive: bool = False
    choices: tuple[str, ...] = ()
    length: int | None = None  # arrays only

    @property
    def type_name(self) -> str:
        d = self.default
        if isinstance(d, bool):
            return "bool"
        if isinstance(d, int):
            return "integer"
        if isinstance(d, float):
            return "double"
        if isinstance(d, str):
            return "string"
        return "double[]"

    def check(self, value: Any) -> Any:
        """Return ``value`` converted to this parameter's type, or raise ParamError."""
        kind = self.type_name
        where = f"parameter {self.name!r}"
        if kind == "bool":
            if not isinstance(value, bool):
                raise ParamError(f"{where} must be true or false, got {value!r}")
            return value
        if kind == "string":
            if not isinstance(value, str):
                raise ParamError(f"{where} must be a string, got {value!r}")
            if self.choices and value not in self.choices:
                raise ParamError(f"{where} must be one of {', '.join(self.choices)}, got {value!r}")
            return value
        if kind == "integer":
            if isinstance(value, bool) or not isinstance(value, int):
                raise ParamError(f"{where} must be an integer, got {value!r}")
            self._check_range(value)
            return value
        if kind == "double":
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParamError(f"{where} must be a number, got {value!r}")
            value = float(value)
            if math.isnan(value):
                raise ParamError(f"{where} must be a number, got NaN")
            self._check_range(value)
            return value
        # double[]
        if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
            raise ParamError(f"{where} must be a list of {self.length} numbers, got {value!r}")
        vals = list(value)
        if self.length is not None and len(vals) != self.length:
            raise ParamError(f"{where} must hold {self.length} numbers, got {len(vals)}")
        out = []
        for v in vals:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ParamError(f"{where} must hold finite numbers, got {v!r}")
            out.append(float(v))
        if self.min is not None and any(v < self.min or (self.min_exclusive and v == self.min) for v in out):
            raise ParamError(f"{where} entries must be {'>' if self.min_exclusive else '>='} {self.min}, got {out}")
        return out

    def _check_range(self, value: float) -> None:
        where = f"parameter {self.name!r}"
        if self.min is not None:
            if value < self.min or (self.min_exclusive and value == self.min):
                raise ParamError(f"{where} must be {'>' if self.min_exclusive else '>='} {self.min}, got {value!r}")
        if self.max is not None and value > self.max:
            raise ParamError(f"{where} must be <= {self.max}, got {value!r}")
        if isinstance(value, float) and math.isinf(value) and self.max is not None:
            raise ParamError(f"{where} must be finite, got {value!r}")


def _p(name, default, description, unit="", **kw) -> ParamSpec:
    return ParamSpec(name, default, description, unit, **kw)


_PERIOD = _p("period", 0.1, "Control period: one step of the loop (the Pioneer 3 sampling time).", "s", min=0.001, max=10.0)
_DURATION = _p("duration", 200.0, "Length of the experiment; after it the node stops stepping (0 = run forever in real time).", "s", min=0.0, max=1e6)
_LOCKSTEP = _p("lockstep", False, "Simulated-time lockstep: act on each step's messages (stamped with the step time, with use_sim_time: true) instead of the wall clock. false (default) = real time, for a real base; the simulation's config files and unicycle-run set true.")
_SAT = _p("saturation", "sinatan", "Saturation S(x): 'sinatan' = sin(arctan(x)) (seed paper) or 'tanh' (reference [16]).", choices=SATURATIONS)
#: Lockstep: the names of the run's nodes (every node that publishes in lockstep has it); see nodes/gate.py.
_WAIT_CMD = _p("wait_for_subscribers", 0, "Publish no command before cmd_vel has this many subscribers matched (the launcher sets it): lockstep holds an answer computed before and sends it then; real time sends nothing before (its subscriber, the base, would not get it either).", "", min=0, max=1000)
_RUN_NODES = _p("run_nodes", "", "Names of the run's nodes, separated by spaces (the launcher sets them); then a subscriber of any other node does not count towards the wait_for_* counts, and every such subscriber that the graph shows must have matched too (nodes/gate.py). Empty: counts only.")
_A = _p("a", 0.2, "Distance from the wheel-axis midpoint B (base_link) to the controlled point h.", "m", min=0.0, min_exclusive=True, max=10.0)


_STAMPED = _p("enable_stamped_cmd_vel", True, "Publish cmd_vel as geometry_msgs/TwistStamped (true; Jazzy diff_drive_controller, TurtleBot3) or Twist (false; ros2aria, Create 3). Named as in Nav2.")
_BASE_FRAME = _p("base_frame_id", "", "header.frame_id of stamped commands; empty = the child_frame_id of the odometry (the base frame, REP-105).")

# Real-time mode only (lockstep ignores these: every topic is reliable, depth 1000, and the plant limits itself).
_QOS = ("best_effort", "reliable")
_ODOM_TIMEOUT = _p("odom_timeout", 0.5, "Real time: odometry that has not arrived for this long stops the robot (one zero command) until it returns.", "s", min=0.0, min_exclusive=True, max=60.0)
_ODOM_QOS = (
    _p("odom_qos_reliability", "best_effort", "Real time: reliability of the odom subscription (best_effort accepts reliable and best-effort publishers; lockstep: reliable).", choices=_QOS),
    _p("odom_qos_depth", 10, "Real time: history depth (keep last) of the odom subscription.", "", min=1, max=1000),
)
_CMD_QOS = (
    _p("cmd_vel_qos_reliability", "reliable", "Real time: reliability of the cmd_vel publisher (reliable reaches reliable and best-effort subscribers; lockstep: reliable).", choices=_QOS),
    _p("cmd_vel_qos_depth", 10, "Real time: history depth (keep last) of the cmd_vel publisher.", "", min=1, max=1000),
)
_PRIORITY = _p("thread_priority", 0, "Real time: SCHED_FIFO priority (1-99) of every thread of the node's process, as ros2_control's controller_manager does (needs root, CAP_SYS_NICE or an rtprio limit; a warning if refused); 0 = normal scheduling.", "", min=0, max=99)
_REPORT = _p("report_period", 10.0, "Real time: interval of the loop-timing report (info log and /diagnostics); 0 = no report.", "s", min=0.0, max=3600.0)
_TIME_ORIGIN = _p("time_origin", 0.0, "Real time: node-clock time (seconds since the epoch) that counts as t = 0; 0 = start now (first tick or first command). Give reference_trajectory and dynamic_compensator the same value so they agree on t = 0.", "s", min=0.0, max=1e11)


def _output_limits() -> tuple[ParamSpec, ...]:
    where = "Real time: limit on the output, applied after the control law (lockstep: not applied, the plant limits itself)"
    return (
        _p("u_max", 0.75, f"{where}: linear velocity |u|.", "m/s", min=0.0, min_exclusive=True, max=100.0),
        _p("w_max", 1.745, f"{where}: angular velocity |w|.", "rad/s", min=0.0, min_exclusive=True, max=100.0),
        _p("du_max", 0.3, f"{where}: linear acceleration |du/dt|.", "m/s^2", min=0.0, min_exclusive=True, max=1000.0),
        _p("dw_max", 1.745, f"{where}: angular acceleration |dw/dt|.", "rad/s^2", min=0.0, min_exclusive=True, max=1000.0),
    )


def _limits(prefix_desc: str) -> tuple[ParamSpec, ...]:
    return (
        _p("u_max", 0.75, f"{prefix_desc} linear velocity limit |u|.", "m/s", min=0.0, min_exclusive=True, max=100.0),
        _p("w_max", 1.745, f"{prefix_desc} angular velocity limit |w|.", "rad/s", min=0.0, min_exclusive=True, max=100.0),
        _p("du_max", 0.3, f"{prefix_desc} linear acceleration limit |du/dt|.", "m/s^2", min=0.0, min_exclusive=True, max=1000.0),
        _p("dw_max", 1.745, f"{prefix_desc} angular acceleration limit |dw/dt|.", "rad/s^2", min=0.0, min_exclusive=True, max=1000.0),
    )


NODE_PARAMS: Mapping[str, tuple[ParamSpec, ...]] = {
    "reference_trajectory": (
        _PERIOD, _DURATION, _LOCKSTEP,
        _p("trajectory", "figure_eight", "Reference kind: a built-in curve, 'waypoints' (a file, see waypoints) or 'path' (nav_msgs/Path on the topic path; ROS only).", choices=(*TRAJECTORIES, "path")),
        _p("radius", 1.0, "r of the figure eight and of the circle.", "m", min=0.0, min_exclusive=True, max=1e4),
        _p("omega", 0.25, "W, angular frequency of the figure eight and circle.", "rad/s", min=-100.0, max=100.0),
        _p("start_time", 0.0, "Time at which the trajectory's t = 0 is; before it the reference holds its first point.", "s", min=0.0, max=1e9),
        _p("offset", [0.0, 0.0], "Shift (x, y) of the whole path in the odom frame (excitation: the centre of its figure eight, the crossing point, where it starts).", "m", length=2),
        _p("radius_step", -0.1, "Circle only: change of the radius every radius_step_period.", "m", min=-1e3, max=1e3),
        _p("radius_step_period", 60.0, "Circle only: time between radius steps.", "s", min=0.0, min_exclusive=True, max=1e6),
        _p("line_start", [1.0, 0.0], "Line only: start point (x, y).", "m", length=2),
        _p("line_velocity", [0.0, 0.25], "Line only: velocity (vx, vy).", "m/s", length=2),
        _p("point", [1.0, -2.0], "Fixed point only: (x, y).", "m", length=2),
        _p("excitation_size", [4.0, 2.0], "Excitation only: extents (x, y) of the space the figure eight fills.", "m", length=2, min=0.0, min_exclusive=True),
        _p("excitation_speed", [0.1, 0.7], "Excitation only: peak speed of h over a loop, slowest and fastest of the sweep (keep the fastest below u_max).", "m/s", length=2, min=0.0, min_exclusive=True),
        _p("excitation_sweep_period", 27.5, "Excitation only: period of the speed sweep (slowest -> fastest -> slowest); best not a whole number of loops, so that each sweep puts its fastest part on another stretch of the path (27.5 s: about 0.6 of the default loop).", "s", min=0.0, min_exclusive=True, max=1e6),
        _p("frame_id", "odom", "Frame of the reference and of the path."),
        _p("waypoints", "", "Waypoints only: CSV (header x,y or t,x,y) or YAML file of the path of h; timed points are followed as given, untimed ones timed within the limits below."),
        _p("corner_tolerance", 0.2, "Waypoints and path: largest distance by which the smooth curve may cut a corner of the untimed points.", "m", min=0.0, min_exclusive=True, max=100.0),
        _p("limit_margin", 0.8, "Waypoints and path: fraction of each limit the timing may use (the rest is left to the controller's corrections).", "", min=0.0, min_exclusive=True, max=1.0),
        *_limits("Waypoints and path: the robot's"),
        _A,
        _p("wait_for_subscribers", 0, "Publish no reference before reference has this many subscribers matched (the launcher sets it); real time without time_origin: t = 0 is the first tick after that; lockstep: the answers to /clock are held until then.", "", min=0, max=1000),
        _RUN_NODES,
        _TIME_ORIGIN,
    ),
    "kinematic_controller": (
        _PERIOD, _LOCKSTEP, _A, _SAT,
        _p("kx", 0.1, "Gain k_x of eq. 7 (slope at zero is kx).", "1/s", min=0.0, min_exclusive=True, max=100.0),
        _p("ky", 0.1, "Gain k_y of eq. 7.", "1/s", min=0.0, min_exclusive=True, max=100.0),
        _p("lx", 0.1, "Saturation level l_x of eq. 7 (largest correction on x).", "m/s", min=0.0, min_exclusive=True, max=100.0),
        _p("ly", 0.1, "Saturation level l_y of eq. 7.", "m/s", min=0.0, min_exclusive=True, max=100.0),
        _p("law", "point_h", "Tracking law: 'point_h' (the paper's eq. 7 on point h, default), 'kanayama' (Kanayama et al. 1990 on the base, toward the reference unicycle whose h follows the reference) or 'pure_pursuit' (Nav2's Regulated Pure Pursuit on the base along reference_path, at the reference's speed); see core/laws.py.", choices=LAWS),
        _p("kanayama_kx", 1.0, "Kanayama: gain K_x on the along-track error e_x.", "1/s", min=0.0, min_exclusive=True, max=100.0),
        _p("kanayama_ky", 4.0, "Kanayama: gain K_y on the cross-track error e_y (critically damped with K_y = K_theta^2 / 4).", "1/m^2", min=0.0, min_exclusive=True, max=1e4),
        _p("kanayama_ktheta", 4.0, "Kanayama: gain K_theta on the heading error sin(e_theta).", "1/m", min=0.0, min_exclusive=True, max=1e3),
        _p("pp_lookahead_time", 1.5, "Pure pursuit: lookahead distance = |measured u| x this (Nav2 lookahead_time).", "s", min=0.0, min_exclusive=True, max=100.0),
        _p("pp_min_lookahead", 0.3, "Pure pursuit: shortest lookahead distance (Nav2 min_lookahead_dist).", "m", min=0.0, min_exclusive=True, max=100.0),
        _p("pp_max_lookahead", 0.9, "Pure pursuit: longest lookahead distance (Nav2 max_lookahead_dist; not below pp_min_lookahead).", "m", min=0.0, min_exclusive=True, max=100.0),
        _p("pp_min_radius", 0.9, "Pure pursuit: curves of smaller radius slow the robot by radius / this (Nav2 regulated_linear_scaling_min_radius).", "m", min=0.0, min_exclusive=True, max=100.0),
        _p("pp_min_speed", 0.25, "Pure pursuit: the curvature regulation slows to no less than this (Nav2 regulated_linear_scaling_min_speed; never above the reference's speed).", "m/s", min=0.0, min_exclusive=True, max=100.0),
        _p("pp_approach_distance", 0.6, "Pure pursuit: within this distance of the path's end, slow by distance / this (Nav2 approach_velocity_scaling_dist).", "m", min=0.0, min_exclusive=True, max=100.0),
        _p("pp_min_approach_speed", 0.05, "Pure pursuit: the approach slows to no less than this (Nav2 min_approach_linear_velocity).", "m/s", min=0.0, min_exclusive=True, max=100.0),
        _p("pp_goal_tolerance", 0.25, "Pure pursuit: within this distance of the path's end the robot stops (Nav2 xy_goal_tolerance).", "m", min=0.0, min_exclusive=True, max=100.0),
        _p("pp_search_distance", 1.0, "Pure pursuit: the closest path point is searched this far along the path ahead of the last one (Nav2 max_robot_pose_search_dist; keeps a crossing path from jumping).", "m", min=0.0, min_exclusive=True, max=1e4),
        _STAMPED,
        _BASE_FRAME,
        _p("trigger", "odom", "Real time: 'odom' steps when odometry arrives (at most once per period; lowest latency) or 'timer' steps on a wall-clock timer at period with the latest odometry.", choices=("odom", "timer")),
        _p("autostart", True, "Real time: track from start-up; false waits for the ~/enable service (std_srvs/SetBool)."),
        _ODOM_TIMEOUT,
        _p("reference_timeout", 0.5, "Real time: a reference that has not arrived for this long (ended or lost) stops the robot at the last point (one zero command, no extrapolation).", "s", min=0.0, min_exclusive=True, max=60.0),
        _p("reference_advance", True, "Real time: use the latest reference sample at each step's time, moved on along its own velocity and acceleration by its age, but by no more than the interval between its last two samples (a reference slower than the steps is otherwise up to one of its periods late); false: use each sample as it came."),
        *_output_limits(),
        *_ODOM_QOS,
        *_CMD_QOS,
        _REPORT,
        _PRIORITY,
        _WAIT_CMD,
        _RUN_NODES,
    ),
    "dynamic_compensator": (
        _PERIOD, _LOCKSTEP, _SAT,
        _p("ku", 4.0, "Gain k_u of T().", "1/s", min=0.0, min_exclusive=True, max=1000.0),
        _p("kw", 4.0, "Gain k_w of T().", "1/s", min=0.0, min_exclusive=True, max=1000.0),
        _p("lu", 1.0, "Saturation level l_u of T().", "m/s^2", min=0.0, min_exclusive=True, max=1000.0),
        _p("lw", 1.0, "Saturation level l_w of T().", "rad/s^2", min=0.0, min_exclusive=True, max=1000.0),
        _p("theta_hat0", [float(v) for v in DEFAULT_THETA_HAT0], "Initial estimate of theta (default: Pioneer 3-DX theta / 1.5, the paper's Case III start); what it is, theta_source says.", "[s, s, s m/rad^2, -, s/m, -]", length=6),
        _p("theta_source", "none", "What theta_hat0 is: 'identified' (your robot's; unicycle-identify --out writes it with theta_hat0) or 'paper' (the paper's Pioneer start: config/case*.yaml, unicycle-sim and unicycle-run on the paper's model set it); 'none' (default): no theta of the robot, so the desired velocities pass through as with compensate: false, estimate held, and the start-up log says so.", choices=THETA_SOURCES),
        _p("theta_min", [-ESTIMATE_ENVELOPE] * 6, "Projection of the estimate: lower bound of each theta_hat_i, applied after every update of eq. 13 (default -1e100: no bound beyond the core's envelope); each <= theta_max (equal: theta_hat_i held at that value), theta_hat0 within.", "[s, s, s m/rad^2, -, s/m, -]", length=6),
        _p("theta_max", [ESTIMATE_ENVELOPE] * 6, "Projection of the estimate: upper bound of each theta_hat_i (default 1e100: no bound).", "[s, s, s m/rad^2, -, s/m, -]", length=6),
        _p("compensate", True, "Apply the dynamic compensation (eq. 10/11; with theta_source identified or paper, else it is off); false passes the desired velocities through (within the output limits) with theta_hat0 held: the kinematic controller alone, for a base that follows its command within a control period (unicycle-identify --out recommends it, see docs/identify.md)."),
        _p("adapt", True, "Run the adaptive law (eq. 13); false keeps theta_hat0 (with compensate: the fixed compensator of eq. 10/11)."),
        _p("adapt_start", 100.0, "Time from which the estimate adapts.", "s", min=0.0, max=1e9),
        _p("measurement_delay", 0.0, "How late the odometry's velocities are (a rolling-mean twist: about half its window; unicycle-identify estimates it); > 0: the law's feedback uses u, w predicted over it with the estimate's model from the commands sent in that time (Smith-predictor style); 0 (default): as measured.", "s", min=0.0, max=1.0),
        _p("gamma", list(DEFAULT_GAMMA), "Adaptation gains gamma (diagonal, > 0).", "", length=6, min=0.0, min_exclusive=True),
        _p("gamma_sigma", list(DEFAULT_GAMMA_SIGMA), "Sigma-modification Gamma (diagonal, >= 0).", "", length=6, min=0.0),
        _STAMPED,
        _BASE_FRAME,
        _ODOM_TIMEOUT,
        _p("desired_timeout", 0.5, "Real time: desired velocities (cmd_vel_desired) that have not arrived for this long stop the robot (one zero command).", "s", min=0.0, min_exclusive=True, max=60.0),
        _TIME_ORIGIN,
        *_output_limits(),
        *_ODOM_QOS,
        *_CMD_QOS,
        _p("cmd_vel_desired_qos_reliability", "reliable", "Real time: reliability of the cmd_vel_desired subscription (reliable keeps the upstream's single stop command; best_effort also accepts best-effort publishers).", choices=_QOS),
        _REPORT,
        _PRIORITY,
        _WAIT_CMD,
        _p("wait_for_theta_subscribers", 0, "Publish nothing before theta_hat has this many subscribers matched too (the launcher sets it).", "", min=0, max=1000),
        _RUN_NODES,
    ),
    "robot_sim": (
        _PERIOD, _DURATION, _LOCKSTEP,
        _p("model", "dynamic", "Plant: 'dynamic' (kinematics + dynamics, Cases II/III), 'kinematic' (Case I) or 'physics' (a MuJoCo differential-drive base with wheel servos and wheel odometry, physics_preset; theta, du_max and dw_max do not apply).", choices=("dynamic", "kinematic", "physics")),
        _p("physics_preset", "light", "Physics base (model: physics): 'light' (Pioneer-like, wheel servo ~0.05 s), 'heavy' (2x chassis mass, quarter torque) or 'slow_servo' (~0.22 s, like the Pioneer's).", choices=PHYSICS_PRESETS),
        _p("physics_file", "", "Physics base from a file instead of physics_preset (model: physics): 'physics: {field: value}' with the fields of core.physics.PhysicsParams, as core.physics_family.to_yaml writes a base of the family (bench/bench_family.py --write-base); empty: physics_preset."),
        _p("theta", list(PIONEER_3DX_THETA), "True dynamic parameters theta1..theta6 of the simulated robot (default: Pioneer 3-DX).", "[s, s, s m/rad^2, -, s/m, -]", length=6),
        _A,
        *_limits("Plant"),
        _p("x0", 0.2, "Initial x of point h.", "m", min=-1e6, max=1e6),
        _p("y0", 0.0, "Initial y of point h.", "m", min=-1e6, max=1e6),
        _p("psi0", 0.0, "Initial heading.", "rad", min=-100.0, max=100.0),
        _p("substeps", 1, "RK4 substeps per control period (1 = one fixed step per period, as the published model with its 3rd-order solver; 2 or more for more accuracy under acceleration clipping).", "", min=1, max=10000),
        _p("noise", False, "Add the reference model's measurement noise to odom (never to ground_truth)."),
        _p("noise_seed", 0, "Seed of the measurement noise.", "", min=0, max=2**63 - 1),
        _p("noise_std_xy", DEFAULT_STD_XY, "Standard deviation of the noise on the position of h.", "m", min=0.0, max=10.0),
        _p("noise_std_uw", DEFAULT_STD_UW, "Standard deviation of the noise on u and w.", "m/s, rad/s", min=0.0, max=10.0),
        _p("odom_frame_id", "odom", "header.frame_id of the odometry."),
        _p("base_frame_id", "base_link", "child_frame_id of the odometry (point B)."),
        _p("enable_stamped_cmd_vel", True, "Subscribe cmd_vel as geometry_msgs/TwistStamped (true, required in lockstep) or Twist (false)."),
        _p("wait_for_subscribers", 0, "Do not start (step 0) before odom has this many subscribers matched (the launcher sets it).", "", min=0, max=1000),
        _p("wait_for_clock_subscribers", 0, "Lockstep: do not start (step 0) before /clock has this many subscriptions (every node with use_sim_time has one; the launcher sets it).", "", min=0, max=1000),
        _p("wait_for_truth_subscribers", 0, "Do not start (step 0) before ground_truth has this many subscribers matched (the launcher sets it).", "", min=0, max=1000),
        _RUN_NODES,
        _p("resend_period", 0.5, "Lockstep: republish the current step if no command arrived within this wall time (discovery, lost messages).", "s", min=0.01, max=60.0),
    ),
    "view_publisher": (
        _LOCKSTEP,
        _p("view_period", 0.1, "Real time: publish the view this often (a viewer's rate), by the wall clock.", "s", min=0.01, max=10.0),
        _p("lockstep_view_period", 1.0, "Lockstep: publish the view of the first step of each such period of the stamps (simulated time; the paths' path_period): a lockstep run goes tens of times faster than real time, a viewer shows tens of frames a second, and each view costs the run CPU; 0 = every step.", "s", min=0.0, max=3600.0),
        _A,
        _p("frame_id", "odom", "Frame of everything the view publishes (the odometry's frame)."),
        _p("base_frame_id", "base_link", "Child frame of the odom -> base transform on /tf (with tf2_msgs, a ROS install)."),
        _p("footprint_length", 0.455, "Length of the base's outline (Pioneer 3-DX).", "m", min=0.0, min_exclusive=True, max=100.0),
        _p("footprint_width", 0.381, "Width of the base's outline.", "m", min=0.0, min_exclusive=True, max=100.0),
        _p("footprint_offset", 0.0, "Centre of the outline ahead of point B (base_link).", "m", min=-100.0, max=100.0),
        _p("path_period", 1.0, "Publish the paths (view/reference_ahead, view/trail_*: hundreds of poses each) and the limits (view/limits: constants) this often, by the stamps (lockstep: simulated time); 0 = with every view. The markers and the error go with every view.", "s", min=0.0, max=3600.0),
        _p("trail_length", 200, "Most positions of h in each trail (ground truth, odometry); the oldest go first.", "", min=1, max=100000),
        _p("trail_spacing", 0.05, "A trail keeps a position of h once h has moved this far from the last one kept.", "m", min=0.0, max=100.0),
        _p("ahead_length", 50, "Most points of reference_path shown ahead of the present reference (view/reference_ahead).", "", min=1, max=100000),
        _p("u_max", 0.75, "The robot's linear velocity limit, drawn beside u (view/limits).", "m/s", min=0.0, min_exclusive=True, max=100.0),
        _p("w_max", 1.745, "The robot's angular velocity limit, drawn beside w (view/limits).", "rad/s", min=0.0, min_exclusive=True, max=100.0),
        _p("publish_tf", True, "Also publish odom -> base_link (from odom) on /tf when tf2_msgs is installed (a ROS install; the PyPI wheels lack it)."),
        _p("wait_for_subscribers", 0, "Lockstep: hold the view (queued, none lost) until each view topic has this many subscribers matched (the launcher sets it).", "", min=0, max=1000),
        _p("nice", 10, "Run the node's threads at least this nice (Linux scheduling priority, 19 = lowest): an observer, it then gets the CPU the control loop's processes leave, and a busy machine delays the loop less; 0 = as started.", "", min=0, max=19),
        _RUN_NODES,
    ),
    "foxglove_server": (
        _p("host", "127.0.0.1", "Address the Foxglove WebSocket server listens on (0.0.0.0: every interface; the data is not encrypted)."),
        _p("port", 8765, "Its port (0: a free one, said in the log).", "", min=0, max=65535),
        _p("topics", "view/markers:visualization_msgs/msg/MarkerArray view/reference_ahead:nav_msgs/msg/Path view/trail_truth:nav_msgs/msg/Path view/trail_odom:nav_msgs/msg/Path view/error:geometry_msgs/msg/Vector3Stamped view/limits:geometry_msgs/msg/TwistStamped reference_path:nav_msgs/msg/Path odom:nav_msgs/msg/Odometry ground_truth:nav_msgs/msg/Odometry cmd_vel_desired:geometry_msgs/msg/TwistStamped cmd_vel:geometry_msgs/msg/TwistStamped theta_hat:std_msgs/msg/Float64MultiArray",
           "Topics served, each name:type, separated by spaces or commas (relative names follow the namespace and remappings); the default: what the repo's Foxglove layout shows."),
        _p("wait_for_client", False, "Subscribe the topics only once a client has subscribed every channel (a run whose gates count this node waits for it)."),
    ),
    "bag_recorder": (
        _p("bag", "", "Bag directory to create (rosbag2: metadata.yaml + one MCAP file); empty = bags/<local date-time>. An existing path is never overwritten."),
        _p("topics", "reference:trajectory_msgs/msg/MultiDOFJointTrajectory reference_path odom:nav_msgs/msg/Odometry ground_truth:nav_msgs/msg/Odometry cmd_vel_desired:geometry_msgs/msg/TwistStamped cmd_vel:geometry_msgs/msg/TwistStamped theta_hat:std_msgs/msg/Float64MultiArray /clock:rosgraph_msgs/msg/Clock",
           "Topics to record, separated by spaces or commas. 'name:type' is subscribed at once (reliable); a bare name once a publisher shows its type in the graph (with the publishers' reliability and durability). Relative names follow the node's namespace and remappings."),
        _p("depth", 1000, "Most messages taken from one subscription per callback (the subscriptions keep all: every message waits until taken).", "", min=1, max=100000),
        _p("discovery_period", 0.2, "How often the graph is checked for publishers of the topics (new topics, new types).", "s", min=0.01, max=60.0),
        _p("log_time", "receive", "Log time of a message in the bag: 'receive' = receive time on the node clock (strictly increasing, as rosbag2) or 'header' = its header stamp (/clock: its time; messages without a header: receive time), the step time in lockstep.", choices=("receive", "header")),
    ),
    "bag_player": (
        _p("bag", "", "Bag to play: a rosbag2 directory (or its .mcap file). Required."),
        _p("rate", 1.0, "Playback rate factor: 2.0 plays twice as fast as recorded.", "", min=0.0, min_exclusive=True, max=1000.0),
        _p("topics", "", "Topics to play (names as recorded), separated by spaces or commas; empty = all. Rename with ROS remapping (-r /odom:=/odom_replayed)."),
        _p("clock", True, "Also republish the bag's recorded /clock (the run's sim time, for nodes with use_sim_time)."),
        _p("depth", 1000, "Queue depth (keep last) of each publisher.", "", min=1, max=100000),
        _p("wait_for_subscribers", 0, "Start playing once every played topic has at least this many matched subscriptions (0 = start at once).", "", min=0, max=1000),
        _p("wait_timeout", 30.0, "Longest wait for wait_for_subscribers; then the player fails (exit status 1).", "s", min=0.0, min_exclusive=True, max=3600.0),
    ),
}

NODES = tuple(NODE_PARAMS)


def spec(node: str, name: str) -> ParamSpec:
    for s in NODE_PARAMS[node]:
        if s.name == name:
            return s
    raise KeyError(name)


def defaults(node: str) -> dict[str, Any]:
    """The default values of a node's parameters (copies of lists)."""
    return {s.name: (list(s.default) if isinstance(s.default, list) else s.default) for s in NODE_PARAMS[node]}


def all_defaults() -> dict[str, dict[str, Any]]:
    return {node: defaults(node) for node in NODE_PARAMS}


def set_lockstep(params: dict[str, dict[str, Any]], lockstep: bool) -> dict[str, dict[str, Any]]:
    """Put every node of ``params`` (``{node: {name: value}}``, changed in
    place and returned) in one time mode: lockstep on simulated time
    (``lockstep: true``, ``use_sim_time: true``: the simulation) or real time
    on the wall clock (both false: the nodes' defaults, for a real base)."""
    for node, values in params.items():
        if any(s.name == "lockstep" for s in NODE_PARAMS.get(node, ())):
            values["lockstep"] = lockstep
        values["use_sim_time"] = lockstep
    return params


def duration_mismatch(plant: float, reference: float) -> str | None:
    """The one rule on the two durations of a run: robot_sim's and
    reference_trajectory's must be equal (else the run ends at the shorter
    and the other side waits for steps that never come, or the plant runs on
    past the reference's end). The problem as a phrase, or None."""
    if plant == reference:
        return None
    return f"robot_sim.duration ({plant:g} s) and reference_trajectory.duration ({reference:g} s) differ"


def validate(node: str, values: Mapping[str, Any]) -> dict[str, Any]:
    """Check ``values`` against the node's table; return them converted."""
    table = {s.name: s for s in NODE_PARAMS[node]}
    out: dict[str, Any] = {}
    for name, value in values.items():
        if name in ROS_BUILTIN:
            continue
        if name not in table:
            raise ParamError(f"unknown parameter {name!r} for node {node!r} (known: {', '.join(sorted(table))})")
        try:
            out[name] = table[name].check(value)
        except ParamError as exc:
            raise ParamError(f"{node}: {exc}") from None
    return out


# Reading and writing parameters files (they need the table above).
from .params_files import (  # noqa: E402,F401 -- re-exported
    load_yaml, read_params_yaml, LEGACY, RECORDED_WITHOUT, load_params_file, yaml_value, render_params_yaml)
