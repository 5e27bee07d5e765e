"""A plain rclpy node of "another stack", run as its own process by test_namespace.py.

It uses only relative topic names, so ``--ros-args -r __ns:=/vessel1`` moves it under a
namespace. It drives the autopilot by publishing ``guidance/mu`` (default QoS: reliable, depth
10) and reads ``odom`` (default reliable subscriber), ``guidance/delta`` and
``guidance/cross_track_error`` (sensor-data subscribers). After ``--seconds`` of wall time it
writes a JSON summary to ``--out`` and exits 0.

    python peer_node.py --seconds 4 --mu -0.5 --out result.json --ros-args -r __ns:=/vessel1
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import rclpy
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from std_msgs.msg import Float64


class Peer(Node):
    def __init__(self, mu: float) -> None:
        super().__init__('peer')
        self.mu = mu
        self.odom: list[tuple[str, float]] = []
        self.delta: list[float] = []
        self.y: list[float] = []
        self.create_subscription(Odometry, 'odom', self._on_odom, 10)
        self.create_subscription(Float64, 'guidance/delta', lambda m: self.delta.append(m.data),
                                 qos_profile_sensor_data)
        self.create_subscription(Float64, 'guidance/cross_track_error',
                                 lambda m: self.y.append(m.data), qos_profile_sensor_data)
        self.pub = self.create_publisher(Float64, 'guidance/mu', 10)
        self.create_timer(0.2, lambda: self.pub.publish(Float64(data=self.mu)))

    def _on_odom(self, m: Odometry) -> None:
        self.odom.append((m.header.frame_id, m.pose.pose.position.y))


def main() -> int:
    argv = rclpy.utilities.remove_ros_args(sys.argv)
    ap = argparse.ArgumentParser()
    ap.add_argument('--seconds', type=float, required=True)
    ap.add_argument('--mu', type=float, required=True)
    ap.add_argument('--out', required=True)
    a = ap.parse_args(argv[1:])
    rclpy.init()
    node = Peer(a.mu)
    end = time.monotonic() + a.seconds
    try:
        while time.monotonic() < end and rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.05)
        result = {'namespace': node.get_namespace(), 'odom': len(node.odom),
                  'odom_frames': sorted({f for f, _ in node.odom}),
                  'first_y_enu': node.odom[0][1] if node.odom else None,
                  'delta': node.delta[:1] + node.delta[-1:], 'n_delta': len(node.delta),
                  'cross_track': node.y[:1] + node.y[-1:], 'n_cross_track': len(node.y)}
        with open(a.out, 'w') as f:
            json.dump(result, f)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
