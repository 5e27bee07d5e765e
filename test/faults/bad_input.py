"""A foreign process that feeds the stack bad input (issue 5, part 2, over real DDS).

``python bad_input.py --rate 100 --duration 6 --out bad.json``: waits (bounded) until its
publishers are matched, then publishes best effort, round robin, at ``--rate`` Hz each:

- odometry that every guidance node must drop: NaN or inf position, a zero or a non-unit
  quaternion, a stamp 10 s in the past or 10 s in the future, a foreign frame_id. Every finite
  one claims to be 123 m off the path, so a command computed from it would show;
- NaN / +inf / -inf on ``cmd/surge`` and ``cmd/rudder``, which the plant must drop.

Writes the number of messages per kind to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Callable

import rclpy
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from std_msgs.msg import Float64

OFF_PATH = 123.0


def _odom(node: Node, stamp_offset: float = 0.0, frame: str = 'odom') -> Odometry:
    m = Odometry()
    t = node.get_clock().now().nanoseconds * 1e-9 + stamp_offset
    m.header.stamp.sec = int(math.floor(t))
    m.header.stamp.nanosec = int((t - math.floor(t)) * 1e9)
    m.header.frame_id = frame
    m.child_frame_id = 'base_link'
    m.pose.pose.position.y = OFF_PATH
    m.pose.pose.orientation.w = 1.0
    m.twist.twist.linear.x = 0.2
    return m


def bad_odometry(node: Node) -> dict[str, Callable[[], Odometry]]:
    """The kinds of bad odometry, each a factory of a fresh message."""
    def nan() -> Odometry:
        m = _odom(node)
        m.pose.pose.position.x = math.nan
        return m

    def inf() -> Odometry:
        m = _odom(node)
        m.pose.pose.position.y = math.inf
        return m

    def zero_quat() -> Odometry:
        m = _odom(node)
        m.pose.pose.orientation.w = 0.0
        return m

    def non_unit_quat() -> Odometry:
        m = _odom(node)
        m.pose.pose.orientation.w = 2.0
        return m

    return {'nan': nan, 'inf': inf, 'zero_quaternion': zero_quat,
            'non_unit_quaternion': non_unit_quat, 'past': lambda: _odom(node, -10.0),
            'future': lambda: _odom(node, 10.0), 'frame': lambda: _odom(node, 0.0, 'map')}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--rate', type=float, default=100.0, help='odometry and commands, Hz each')
    ap.add_argument('--duration', type=float, default=6.0, help='seconds of bad input')
    ap.add_argument('--subscribers', type=int, default=2, help='odom subscriptions to wait for')
    ap.add_argument('--wait', type=float, default=20.0, help='bound of that wait, s')
    ap.add_argument('--out', type=Path, required=True)
    args = ap.parse_args()
    rclpy.init()
    node = rclpy.create_node('bad_input')
    odom = node.create_publisher(Odometry, 'odom', qos_profile_sensor_data)
    cmds = [node.create_publisher(Float64, t, qos_profile_sensor_data)
            for t in ('cmd/surge', 'cmd/rudder')]
    end_wait = time.monotonic() + args.wait
    while (odom.get_subscription_count() < args.subscribers
           or min(c.get_subscription_count() for c in cmds) < 1) \
            and time.monotonic() < end_wait:
        time.sleep(0.05)  # polling the graph (bounded), not synchronisation by sleep
    kinds = bad_odometry(node)
    names = list(kinds)
    cmd_values = [math.nan, math.inf, -math.inf]
    counts = {k: 0 for k in names} | {'cmd': 0}
    period = 1.0 / args.rate
    t0 = time.monotonic()
    next_t = t0
    i = 0
    while time.monotonic() - t0 < args.duration:
        now = time.monotonic()
        if now < next_t:
            time.sleep(next_t - now)  # pacing
        kind = names[i % len(names)]
        odom.publish(kinds[kind]())
        counts[kind] += 1
        value = cmd_values[i % len(cmd_values)]
        for c in cmds:
            c.publish(Float64(data=value))
        counts['cmd'] += 1
        i += 1
        next_t += period
    args.out.write_text(json.dumps(counts))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
