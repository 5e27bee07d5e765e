"""``stack/ready`` reaches a late reader with every node's announcement.

The topic has no key: a keep-last-1 reader keeps one sample for all of its writers. A reader
that joins after the nodes announced is sent every writer's latest sample at once, and with
depth 1 all but one were overwritten before its callback ran; because nodes announce only
changes, the plant's start barrier then waited for ever ('not ready: [autopilot]' while the
autopilot had said 'ready', in loaded test runs). The reader QoS the stack uses
(:data:`READY_SUB_QOS`) keeps them all. The reader here is not spun while the samples arrive,
which is what a starved callback looks like, so the outcome does not depend on the load.
"""

from __future__ import annotations

import time

import pytest
from node_helpers import Spinner, wait_for
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import String

from los_mpc_guidance import contract
from los_mpc_guidance.nodes.common import READY_QOS, READY_SUB_QOS

pytestmark = pytest.mark.ros

NODES = ('autopilot', 'mpc_planner', 'test_observer', 'mcap_recorder', 'another')


def _late_reader(spinner: Spinner, qos: object) -> set[str]:
    """Announce from every writer, then subscribe and let samples arrive without spinning the
    reader; then take what it holds."""
    writers = []
    for name in NODES:
        n = spinner.add(Node(f'{name}_w', context=spinner.ctx))
        pub = n.create_publisher(String, contract.READY, READY_QOS)
        pub.publish(String(data=contract.format_ready(name, True)))
        writers.append(pub)
    reader = Node('late_reader', context=spinner.ctx)   # its own executor, not spun yet
    got: set[str] = set()
    reader.create_subscription(String, contract.READY,
                               lambda m: got.add(contract.parse_ready(m.data).node), qos)
    try:
        wait_for(lambda: reader.count_publishers(contract.READY) >= len(NODES), 10.0,
                 'the reader to discover every writer')
        # every writer matched on the reader's side; the historical samples follow at once
        wait_for(lambda: all(p.get_subscription_count() >= 1 for p in writers), 10.0,
                 'every writer to match the reader')
        time.sleep(2.0)  # (not a synchronisation: the callback is held back on purpose)
        ex = SingleThreadedExecutor(context=spinner.ctx)
        ex.add_node(reader)
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        ex.shutdown(timeout_sec=1.0)
    finally:
        reader.destroy_node()
    return got


def test_a_late_reader_gets_every_nodes_announcement(spinner: Spinner) -> None:
    got = _late_reader(spinner, READY_SUB_QOS)
    assert got == set(NODES), f'announcements lost: {sorted(set(NODES) - got)}'


def test_a_keep_last_1_reader_loses_announcements(spinner: Spinner) -> None:
    """The mechanism the stack's reader QoS avoids (so the test above can fail): depth 1."""
    from rclpy.qos import QoSProfile
    shallow = QoSProfile(reliability=READY_SUB_QOS.reliability,
                         durability=READY_SUB_QOS.durability, history=READY_SUB_QOS.history,
                         depth=1)
    got = _late_reader(spinner, shallow)
    assert len(got) < len(NODES), got
