"""A foreign ``odom`` writer of its own process, run by test_trust_lockstep.py: floods the
absolute topic ``/odom`` at ``--rate`` Hz (reliable, transient local, keep-last 1000: a stack
node's publisher QoS) with valid odometry - the frames the nodes expect, the stamp of the latest
``/clock``, a plausible pose - marked in a covariance entry only the test reads. From start-up
on, so a flood that begins before the run can be tested; prints its count and rate every 2 s.

    python flood_writer.py --rate 1000 --ros-args -r __node:=vessel_plant -r __ns:=/other
"""

from __future__ import annotations

import argparse
import sys
import threading
import time

import rclpy
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock

from los_mpc_guidance.nodes.common import LOCKSTEP_PUB_QOS

#: the covariance entry (pose, index 35) that marks this writer's odometry
MARK = 12345.0


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('--rate', type=float, default=1000.0)
    args, ros = ap.parse_known_args()
    rclpy.init(args=[sys.argv[0], *ros])
    node = Node('flood_writer')
    pub = node.create_publisher(Odometry, '/odom', LOCKSTEP_PUB_QOS)
    msg = Odometry()
    msg.header.frame_id, msg.child_frame_id = 'odom', 'base_link'
    msg.pose.pose.position.y = -4.0
    msg.pose.pose.orientation.w = 1.0
    msg.twist.twist.linear.x = 1.0
    cov = [0.0] * 36
    cov[35] = MARK
    msg.pose.covariance = cov

    raw = [serialize_message(msg)]  # published serialized: a flood at the pace asked for

    def on_clock(c: Clock) -> None:
        msg.header.stamp = c.clock
        raw[0] = serialize_message(msg)
    node.create_subscription(Clock, '/clock', on_clock,
                             QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    done = threading.Event()
    ex = SingleThreadedExecutor()
    ex.add_node(node)

    def spin() -> None:
        while not done.is_set() and rclpy.ok():
            ex.spin_once(timeout_sec=0.1)
    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    sent, t0 = 0, time.monotonic()
    nxt, report = t0, t0 + 2.0
    try:
        while rclpy.ok():
            pub.publish(raw[0])
            sent += 1
            now = time.monotonic()
            if now >= report:
                report += 2.0
                print(f'flood: sent {sent} at {sent / (now - t0):.0f} Hz', flush=True)
            nxt += 1.0 / args.rate
            time.sleep(max(0.0, nxt - time.monotonic()))  # paces the flood, bounds nothing
    except KeyboardInterrupt:
        pass
    finally:
        done.set()
        spinner.join(5.0)
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
