"""Fixtures of the example's tests. The stack, the private domain and replay come from the
los_mpc_guidance pytest plugin (``lmg_domain``, ``lmg_stack``, ``lmg_replay``); this file only
adds the user's own node, run in this process on the test's domain."""

from __future__ import annotations

import threading
from typing import Iterator

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from lmg_monitor.monitor_node import XteMonitor
from los_mpc_guidance.testing import Domain


@pytest.fixture
def monitor(lmg_domain: Domain) -> Iterator[XteMonitor]:
    """The user's monitor node, spinning on a thread in a private context on ``lmg_domain``."""
    ctx = Context()
    rclpy.init(context=ctx, domain_id=lmg_domain.domain_id)
    node = XteMonitor(context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set() and ctx.ok():
            ex.spin_once(timeout_sec=0.05)
    t = threading.Thread(target=spin, daemon=True)
    t.start()
    try:
        yield node
    finally:
        stop.set()
        t.join(5.0)
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
