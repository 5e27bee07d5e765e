"""A foreign odometry publisher for the load test: floods ``odom`` at ``--rate`` Hz.

Run as a child process (own domain through ROS_DOMAIN_ID, loopback discovery):
``python odom_flood.py --rate 1000 --duration 10 --out flood.json``. It waits (bounded by
``--wait``) until ``--subscribers`` subscriptions match, then publishes nav_msgs/Odometry
best effort, paced on the monotonic clock, stamped with the current time and framed
``--frame-id`` (default ``foreign_odom``: every guidance node must drop it), and finally writes
``{"published": N, "seconds": S, "rate_hz": N / S}`` to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import rclpy
from nav_msgs.msg import Odometry
from rclpy.qos import qos_profile_sensor_data


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--rate', type=float, default=1000.0, help='messages per second')
    ap.add_argument('--duration', type=float, default=10.0, help='seconds of flooding')
    ap.add_argument('--frame-id', default='foreign_odom')
    ap.add_argument('--subscribers', type=int, default=2, help='wait for this many')
    ap.add_argument('--wait', type=float, default=20.0, help='bound of that wait, s')
    ap.add_argument('--out', type=Path, required=True)
    args = ap.parse_args()
    rclpy.init()
    node = rclpy.create_node('odom_flood')
    pub = node.create_publisher(Odometry, 'odom', qos_profile_sensor_data)
    end_wait = time.monotonic() + args.wait
    while pub.get_subscription_count() < args.subscribers and time.monotonic() < end_wait:
        time.sleep(0.05)  # polling the graph (bounded), not synchronisation by sleep
    msg = Odometry()
    msg.header.frame_id = args.frame_id
    msg.child_frame_id = 'base_link'
    msg.pose.pose.orientation.w = 1.0
    period = 1.0 / args.rate
    n = 0
    t0 = time.monotonic()
    next_t = t0
    try:
        while True:
            now = time.monotonic()
            if now - t0 >= args.duration:
                break
            if now < next_t:
                time.sleep(next_t - now)  # pacing of the flood
            msg.header.stamp = node.get_clock().now().to_msg()
            msg.pose.pose.position.x = float(n)
            pub.publish(msg)
            n += 1
            next_t += period
    except KeyboardInterrupt:
        pass
    seconds = time.monotonic() - t0
    args.out.write_text(json.dumps({'published': n, 'seconds': seconds,
                                    'rate_hz': n / seconds if seconds > 0 else 0.0}))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
