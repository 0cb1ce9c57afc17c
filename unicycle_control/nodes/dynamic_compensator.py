"""``dynamic_compensator``: the adaptive dynamic compensation of eq. 10/11
with the robust adaptive law of eq. 13.

Subscribes the kinematic controller's desired velocities
(``cmd_vel_desired``) and ``odom`` (measured u, w), publishes the
compensated command ``cmd_vel`` (u_ref, w_ref) and the estimate in use,
``theta_hat`` (std_msgs/Float64MultiArray, 6 values), once per step.

Lockstep: computes once it holds a desired command and odom with the same
stamp. Real time: computes on each desired command with the latest odom.
Time for ``adapt_start`` counts from the first command received.
"""
from __future__ import annotations

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from ..core.compensator import CompensatorGains, DynamicCompensator
from .common import RELIABLE_DEEP, ConfigError, ParameterizedNode, run
from .conversions import InvalidMessage, odom_from_msg, stamp_ns, twist, twist_stamped


def gains_from(p) -> CompensatorGains:
    return CompensatorGains(ku=p["ku"], kw=p["kw"], lu=p["lu"], lw=p["lw"], saturation=p["saturation"],
                            gamma=tuple(p["gamma"]), gamma_sigma=tuple(p["gamma_sigma"]))


def theta_msg(theta) -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label="theta_hat", size=6, stride=6)]
    msg.data = [float(v) for v in theta]
    return msg


class DynamicCompensatorNode(ParameterizedNode):
    TABLE = "dynamic_compensator"
    READ_ONLY = frozenset({"lockstep", "period", "enable_stamped_cmd_vel", "theta_hat0"})

    def __init__(self) -> None:
        super().__init__("dynamic_compensator")
        p = self.p
        stamped = p["enable_stamped_cmd_vel"]
        if p["lockstep"] and not stamped:
            raise ConfigError("dynamic_compensator: lockstep needs stamped commands (enable_stamped_cmd_vel: true)")
        self._comp = DynamicCompensator(gains_from(p), tuple(p["theta_hat0"]), p["adapt"], p["adapt_start"])
        msg_type = TwistStamped if stamped else Twist
        self.pub = self.create_publisher(msg_type, "cmd_vel", RELIABLE_DEEP)
        self.pub_theta = self.create_publisher(Float64MultiArray, "theta_hat", RELIABLE_DEEP)
        self.create_subscription(msg_type, "cmd_vel_desired", self._on_desired, RELIABLE_DEEP)
        self.create_subscription(Odometry, "odom", self._on_odom, RELIABLE_DEEP)
        self._desired: dict[int, tuple[float, float]] = {}
        self._odom: dict[int, object] = {}
        self._latest_odom = None
        self._origin_ns: int | None = None
        self._last_stamp = -1
        self._last_out = None
        self.get_logger().info(
            f"compensating {self.resolve_topic_name('cmd_vel_desired')} -> {self.pub.topic_name}; "
            f"adaptation {'on from t = %g s' % p['adapt_start'] if p['adapt'] else 'off'}")

    def check_parameters(self, values) -> None:
        gains_from(values)

    def on_parameters(self, changed) -> None:
        self._comp.gains = gains_from(self.p)
        self._comp.adapt = self.p["adapt"]
        self._comp.adapt_start = self.p["adapt_start"]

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

    def _on_desired(self, msg) -> None:
        tw = msg.twist if isinstance(msg, TwistStamped) else msg
        vd = (tw.linear.x, tw.angular.z)
        if self.p["lockstep"]:
            self._offer(stamp_ns(msg.header.stamp), self._desired, vd)
            return
        if self._latest_odom is None:
            return
        stamp = stamp_ns(msg.header.stamp) if isinstance(msg, TwistStamped) else self.get_clock().now().nanoseconds
        self._publish(*self._compute(stamp, vd, self._latest_odom))

    def _offer(self, stamp: int, store: dict, value) -> None:
        if stamp == self._last_stamp:
            self._publish(*self._last_out)  # a resent step: same answer again
            return
        if stamp < self._last_stamp:
            return
        store[stamp] = value
        if stamp in self._desired and stamp in self._odom:
            out = self._compute(stamp, self._desired.pop(stamp), self._odom.pop(stamp))
            for buf in (self._desired, self._odom):
                for old in [s for s in buf if s < stamp]:
                    del buf[old]
            self._last_stamp, self._last_out = stamp, out
            self._publish(*out)

    def _compute(self, stamp: int, vd: tuple[float, float], odom):
        if self._origin_ns is None:
            self._origin_ns = stamp
        t = (stamp - self._origin_ns) / 1e9
        out = self._comp.step(t, vd[0], vd[1], odom.u, odom.w)
        if self.p["enable_stamped_cmd_vel"]:
            cmd = twist_stamped(stamp, self.p["base_frame_id"], out.u_ref, out.w_ref)
        else:
            cmd = twist(out.u_ref, out.w_ref)
        return cmd, theta_msg(out.theta_hat)

    def _publish(self, cmd, theta) -> None:
        self.pub.publish(cmd)
        self.pub_theta.publish(theta)


def main(args: list[str] | None = None) -> int:
    return run(DynamicCompensatorNode, args, prog="dynamic_compensator")


if __name__ == "__main__":
    raise SystemExit(main())
