"""``xte_monitor``: subscribes to the guidance's stamped ``guidance/state`` (``[stamp, Delta,
mu, y]``, los_mpc_guidance's contract) and publishes ``monitor/alarm`` (std_msgs/Bool, reliable,
transient local) whenever the alarm changes."""

from __future__ import annotations

from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Bool, Float64MultiArray

from .monitor import CrossTrackMonitor, MonitorParams

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


class XteMonitor(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__('xte_monitor', **kwargs)
        d = MonitorParams()
        params = MonitorParams(
            threshold_m=float(self.declare_parameter('threshold_m', d.threshold_m).value),
            hold_s=float(self.declare_parameter('hold_s', d.hold_s).value),
            arm_after_s=float(self.declare_parameter('arm_after_s', d.arm_after_s).value))
        self.monitor = CrossTrackMonitor(params)
        self.changes: list[tuple[float, bool]] = []
        self._pub = self.create_publisher(Bool, 'monitor/alarm', LATCHED)
        self._pub.publish(Bool(data=False))
        # keep-last 1000: a reliable reader's samples not yet taken are replaced by newer ones,
        # so the depth is how long this node's executor may fall behind without losing one (20 s
        # of the 50-Hz stream, 5 s of a bag replayed at x4)
        self.create_subscription(Float64MultiArray, 'guidance/state', self._on_state, 1000)

    def _on_state(self, msg: Float64MultiArray) -> None:
        if len(msg.data) < 4:
            return
        t, y = float(msg.data[0]), float(msg.data[3])
        before = self.monitor.alarm
        if self.monitor.update(t, y) != before:
            self.changes.append((t, self.monitor.alarm))
            self._pub.publish(Bool(data=self.monitor.alarm))
            self.get_logger().warning(f'cross-track alarm {"ON" if self.monitor.alarm else "off"}'
                                      f' at t = {t:.2f} s (|y| = {abs(y):.3f} m)')


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args)
    node = XteMonitor()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
