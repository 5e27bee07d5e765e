"""Helpers of the in-process node tests: a background executor and bounded waits."""

from __future__ import annotations

import threading
import time
from typing import Callable, TypeVar

from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from los_mpc_guidance.core import frames

N = TypeVar('N', bound=Node)


class Spinner:
    """Nodes added here spin in one background executor; teardown destroys them in order."""

    def __init__(self, ctx: Context) -> None:
        self.ctx = ctx
        self.executor = SingleThreadedExecutor(context=ctx)
        self.nodes: list[Node] = []
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._stop = False
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop and self.ctx.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def add(self, node: N) -> N:
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def close(self) -> None:
        self._stop = True
        self._thread.join(timeout=5.0)
        assert not self._thread.is_alive(), 'executor thread did not stop'
        for n in reversed(self.nodes):
            self.executor.remove_node(n)
            n.destroy_node()
        self.executor.shutdown(timeout_sec=2.0)



def wait_for(cond: Callable[[], bool], timeout: float, what: str) -> None:
    """Poll ``cond`` until true; fail the test after ``timeout`` s (a bounded wait)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return
        time.sleep(0.01)
    raise AssertionError(f'timed out after {timeout} s waiting for {what}')


def odometry(node: Node, y_enu: float = -4.0, yaw: float = 0.0, u: float = 0.2) -> Odometry:
    """An odometry message stamped now by ``node``: in ``odom`` at (0, ``y_enu``) (4 m to
    starboard of the path along +x by default), heading ``yaw``, surge ``u``."""
    m = Odometry()
    m.header.stamp = node.get_clock().now().to_msg()
    m.header.frame_id, m.child_frame_id = 'odom', 'base_link'
    m.pose.pose.position.y = y_enu
    o = m.pose.pose.orientation
    o.x, o.y, o.z, o.w = frames.yaw_to_quaternion(yaw)
    m.twist.twist.linear.x = u
    return m
