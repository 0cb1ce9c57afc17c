"""``kinematic_controller``: the trajectory tracker of eq. 7.

Subscribes ``reference`` (trajectory_msgs/MultiDOFJointTrajectory) and
``odom`` (nav_msgs/Odometry of base_link; point h is ``a`` ahead of it) and
publishes the desired velocities (ud, wd) as ``cmd_vel``
(geometry_msgs/TwistStamped, or Twist with ``enable_stamped_cmd_vel: false``).
Alone it tracks a trajectory with any differential-drive base; in Case III
its output is remapped to ``cmd_vel_desired`` for the dynamic compensator.

Lockstep: computes once it holds odom and reference with the same stamp, and
stamps the command with it. Real time: a timer at ``period`` uses the latest
odom and reference.
"""
from __future__ import annotations

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from trajectory_msgs.msg import MultiDOFJointTrajectory

from ..core.geometry import h_from_base
from ..core.kinematic import KinematicGains, kinematic_control
from .common import RELIABLE_DEEP, ParameterizedNode, run
from .conversions import InvalidMessage, odom_from_msg, reference_from_msg, twist, twist_stamped


def gains_from(p) -> KinematicGains:
    return KinematicGains(kx=p["kx"], ky=p["ky"], lx=p["lx"], ly=p["ly"], a=p["a"], saturation=p["saturation"])


class KinematicController(ParameterizedNode):
    TABLE = "kinematic_controller"
    READ_ONLY = frozenset({"lockstep", "period", "enable_stamped_cmd_vel"})

    def __init__(self) -> None:
        super().__init__()
        self._gains = gains_from(self.p)
        stamped = self.p["enable_stamped_cmd_vel"]
        self.pub = self.create_publisher(TwistStamped if stamped else Twist, "cmd_vel", RELIABLE_DEEP)
        self.create_subscription(Odometry, "odom", self._on_odom, RELIABLE_DEEP)
        self.create_subscription(MultiDOFJointTrajectory, "reference", self._on_reference, RELIABLE_DEEP)
        self._odom: dict[int, object] = {}
        self._ref: dict[int, object] = {}
        self._last_stamp = -1
        self._last_msg = None
        if not self.p["lockstep"]:
            self.create_timer(self.p["period"], self._on_timer)
        self.get_logger().info(
            f"publishing {'geometry_msgs/TwistStamped' if stamped else 'geometry_msgs/Twist'} on "
            f"{self.pub.topic_name}; saturation {self.p['saturation']}, "
            f"{'lockstep' if self.p['lockstep'] else 'real time at %g Hz' % (1.0 / self.p['period'])}")

    def check_parameters(self, values) -> None:
        gains_from(values)

    def on_parameters(self, changed) -> None:
        self._gains = gains_from(self.p)

    def _command(self, stamp: int, odom, ref):
        xh, yh = h_from_base(odom.xb, odom.yb, odom.psi, self._gains.a)
        ud, wd = kinematic_control(self._gains, ref.xd, ref.yd, ref.vxd, ref.vyd, xh, yh, odom.psi)
        if self.p["enable_stamped_cmd_vel"]:
            return twist_stamped(stamp, self.p["base_frame_id"], ud, wd)
        return twist(ud, wd)

    # -- lockstep -----------------------------------------------------------------
    def _on_odom(self, msg: Odometry) -> None:
        try:
            odom = odom_from_msg(msg)
        except InvalidMessage as exc:
            self.get_logger().warning(f"odometry rejected: {exc}", throttle_duration_sec=1.0)
            return
        if self.p["lockstep"]:
            self._offer(odom.stamp_ns, self._odom, odom)
        else:
            self._latest_odom = odom

    def _on_reference(self, msg: MultiDOFJointTrajectory) -> None:
        try:
            stamp, ref = reference_from_msg(msg)
        except InvalidMessage as exc:
            self.get_logger().warning(f"reference rejected: {exc}", throttle_duration_sec=1.0)
            return
        if self.p["lockstep"]:
            self._offer(stamp, self._ref, ref)
        else:
            self._latest_ref = ref

    def _offer(self, stamp: int, store: dict, value) -> None:
        if stamp == self._last_stamp:
            self.pub.publish(self._last_msg)  # a resent step: same answer again
            return
        if stamp < self._last_stamp:
            return
        store[stamp] = value
        if stamp in self._odom and stamp in self._ref:
            msg = self._command(stamp, self._odom.pop(stamp), self._ref.pop(stamp))
            self._last_stamp, self._last_msg = stamp, msg
            for buf in (self._odom, self._ref):
                for old in [s for s in buf if s < stamp]:
                    del buf[old]
            self.pub.publish(msg)

    # -- real time ----------------------------------------------------------------
    _latest_odom = None
    _latest_ref = None

    def _on_timer(self) -> None:
        if self._latest_odom is None or self._latest_ref is None:
            return
        now = self.get_clock().now().nanoseconds
        self.pub.publish(self._command(now, self._latest_odom, self._latest_ref))


def main(args: list[str] | None = None) -> int:
    return run(KinematicController, args, prog="kinematic_controller")


if __name__ == "__main__":
    raise SystemExit(main())
