"""The recorder's discovery once every publisher is matched: no full graph query per tick while
nothing changes, and a full one within a few ticks of a new publisher (in this process, a
private context). Counts of ticks, not wall time: a busy machine only makes the ticks late."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable, Iterator

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64

from los_mpc_guidance.bag.reader import open_bag
from los_mpc_guidance.nodes.mcap_recorder import FULL_DISCOVERY_S, McapRecorder

pytestmark = pytest.mark.ros
PERIOD_S = 0.05
TOPIC = '/guidance/mu'


@pytest.fixture
def context(ros_domain_id: int) -> Iterator[Context]:
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain_id)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def _spin_until(ex: SingleThreadedExecutor, cond: Callable[[], bool], what: str,
                timeout: float = 60.0) -> None:
    """Spin until ``cond``; the bound only stops a hang (generous: a loaded machine)."""
    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, f'not within {timeout} s: {what}'
        ex.spin_once(timeout_sec=0.02)


def test_settled_discovery_queries_only_on_change(context: Context, tmp_path: Path) -> None:
    rec = McapRecorder(context=context, parameter_overrides=[
        Parameter('output_dir', value=str(tmp_path / 'b')),
        Parameter('topics', value=['guidance/mu', 'guidance/delta']),
        Parameter('discovery_period_s', value=PERIOD_S)])
    pubs = rclpy.create_node('pubs', context=context)
    reliable = pubs.create_publisher(Float64, 'guidance/mu', 10)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(rec)
    ex.add_node(pubs)
    late = None
    try:
        _spin_until(ex, lambda: rec.ready and 'pubs' in rec.matched, 'the recorder ready')
        # settled: ticks go on, full queries do not (the periodic full one is
        # FULL_DISCOVERY_S / PERIOD_S ticks apart)
        ticks0, full0 = rec.discovery_ticks, rec.full_discoveries
        quiet = int(FULL_DISCOVERY_S / PERIOD_S) // 2
        _spin_until(ex, lambda: rec.discovery_ticks >= ticks0 + quiet, f'{quiet} ticks')
        assert rec.full_discoveries - full0 <= 1, (rec.full_discoveries - full0, quiet)
        # a best-effort publisher appears: the counts change, a full discovery follows within
        # a few ticks and re-subscribes best effort
        late = rclpy.create_node('late', context=context)
        weak = late.create_publisher(Float64, 'guidance/mu', QoSProfile(
            depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        ex.add_node(late)
        _spin_until(ex, lambda: rec.count_publishers(TOPIC) == 2, 'the graph shows both')
        ticks1, full1 = rec.discovery_ticks, rec.full_discoveries
        _spin_until(ex, lambda: rec.discovery_ticks >= ticks1 + 3, '3 ticks')
        assert rec.full_discoveries > full1, 'the new publisher did not start a full discovery'
        _spin_until(ex, lambda: not rec._recorded[TOPIC].reliable
                    and rec._recorded[TOPIC].old_sub is None
                    and rec.ready and set(rec.matched) == {'pubs', 'late'},
                    'the re-subscription matching both publishers')
        for i in range(5):
            reliable.publish(Float64(data=float(i)))
            weak.publish(Float64(data=100.0 + i))
        _spin_until(ex, lambda: rec.counts.get(TOPIC, 0) >= 10, 'the 10 messages received')
    finally:
        rec.close()
        ex.shutdown()
        if late is not None:
            late.destroy_node()
        pubs.destroy_node()
        rec.destroy_node()
    bag = open_bag(tmp_path / 'b', strict=True)
    got = sorted(bag.decode(m).data for m in bag.messages([TOPIC]))
    assert got == [0.0, 1.0, 2.0, 3.0, 4.0, 100.0, 101.0, 102.0, 103.0, 104.0]
