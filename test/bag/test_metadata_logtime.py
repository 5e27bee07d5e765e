"""Without DDS: a topic whose offered QoS changes while recording keeps one truth in
metadata.yaml, channels and Statistics (every reader reads every message, also across split
files); the log-time rules read stamps from CDR bytes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from agreement import check_agreement
from conftest import F64_TYPE, f64_cdr
from rosbags.typesys import Stores, get_typestore

from los_mpc_guidance.bag.logtime import StampRule, log_time_ns, stamp_rule
from los_mpc_guidance.bag.metadata import default_qos
from los_mpc_guidance.bag.writer import BagWriter

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types


def test_changed_qos_keeps_one_truth_across_split_files(tmp_path: Path) -> None:
    bag = tmp_path / 'q'
    with BagWriter(bag, split_duration_ns=10**9) as w:
        w.add_topic('/a', F64_TYPE, [default_qos()])
        w.add_topic('/b', F64_TYPE, [])             # first message before discovery
        for i in range(300):
            if i == 100:   # a second publisher appears, with other QoS
                w.add_topic('/a', F64_TYPE, [default_qos(), default_qos('best_effort')])
                w.add_topic('/b', F64_TYPE, [default_qos(durability='transient_local')])
            w.write('/a', 10**9 + i * 10**7, f64_cdr(float(i)))
            w.write('/b', 10**9 + i * 10**7 + 1, f64_cdr(float(i)))
    assert len(list(bag.glob('*.mcap'))) == 3
    assert w.later_qos['/a'] == [[default_qos(), default_qos('best_effort')]]
    assert check_agreement(bag) == {'/a': 300, '/b': 300}


def _multi(values: list[float]) -> bytes:
    m = T['std_msgs/msg/Float64MultiArray'](
        layout=T['std_msgs/msg/MultiArrayLayout'](
            dim=[T['std_msgs/msg/MultiArrayDimension'](label='stamp_s thrust_surge_n x', size=3,
                                                       stride=3)], data_offset=0),
        data=np.array(values, dtype=np.float64))
    return bytes(TS.serialize_cdr(m, 'std_msgs/msg/Float64MultiArray'))


def test_log_time_rules() -> None:
    assert stamp_rule('/odom', 'nav_msgs/msg/Odometry') is StampRule.HEADER
    assert stamp_rule('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray') is StampRule.HEADER
    assert stamp_rule('/clock', 'rosgraph_msgs/msg/Clock') is StampRule.CLOCK
    for t in ('/cmd/stamped', '/v1/guidance/state', '/guidance/mu_stamped'):
        assert stamp_rule(t, 'std_msgs/msg/Float64MultiArray') is StampRule.STAMP_S
    assert stamp_rule('/guidance/mu_bounds', 'std_msgs/msg/Float64MultiArray') \
        is StampRule.RECEPTION
    assert stamp_rule('/cmd/surge', F64_TYPE) is StampRule.RECEPTION
    clock = T['rosgraph_msgs/msg/Clock'](clock=T['builtin_interfaces/msg/Time'](
        sec=12, nanosec=340_000_000))
    assert log_time_ns(StampRule.CLOCK, TS.serialize_cdr(clock, 'rosgraph_msgs/msg/Clock'),
                       5) == 12_340_000_000
    assert log_time_ns(StampRule.STAMP_S, _multi([28.7, 1.0, 2.0]), 5) == 28_700_000_000
    assert log_time_ns(StampRule.STAMP_S, _multi([]), 5) == 5          # no stamp: fallback
    assert log_time_ns(StampRule.RECEPTION, f64_cdr(3.0), 77) == 77
    # a big-endian Clock (encapsulation 0x0000) reads the same
    be = b'\x00\x00\x00\x00' + (12).to_bytes(4, 'big') + (5).to_bytes(4, 'big')
    assert log_time_ns(StampRule.CLOCK, be, 0) == 12_000_000_005


@pytest.mark.parametrize('stamp, sim, want', [(0, False, 999), (1, False, 1), (0, True, 0)])
def test_header_stamp_zero_falls_back_unless_sim_time(stamp: int, sim: bool, want: int) -> None:
    from stack_bags import odom_cdr
    assert log_time_ns(StampRule.HEADER, odom_cdr(stamp, 1.0), 999, zero_is_time=sim) == want


def test_replay_order_is_log_time_order() -> None:
    """Log times follow the stamps, not arrival: replay re-orders (ties keep file order)."""
    from los_mpc_guidance.bag.reader import RawMessage
    from los_mpc_guidance.tools.bag_replay import in_log_time_order
    msgs = [RawMessage(name, 't', t, 0, b'') for name, t in
            [('clock', 20), ('odom', 20), ('y', 0), ('clock', 40), ('y', 20), ('odom', 40)]]
    got = [(m.topic, m.log_time) for m in in_log_time_order(msgs, window=3)]
    assert got == [('y', 0), ('clock', 20), ('odom', 20), ('y', 20), ('clock', 40),
                   ('odom', 40)]
