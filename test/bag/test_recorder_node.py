"""The recorder node in this process (private context): parameters from config/guidance.yaml,
bad parameters refused with the rule, and an in-process record of a raw publisher."""

from __future__ import annotations

import struct
import time
from pathlib import Path
from typing import Iterator

import pytest
import rclpy
import yaml
from conftest import REPO
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64

from los_mpc_guidance.bag.reader import open_bag
from los_mpc_guidance.errors import ParameterError
from los_mpc_guidance.nodes.mcap_recorder import DEFAULT_TOPICS, McapRecorder, RecorderConfig

pytestmark = pytest.mark.ros
CONFIG = REPO / 'config' / 'guidance.yaml'


@pytest.fixture
def context(ros_domain_id: int) -> Iterator[Context]:
    """A private rclpy context on the test's own domain."""
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain_id)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def test_parameters_come_from_the_config_file(context: Context, tmp_path: Path) -> None:
    node = McapRecorder(context=context,
                        cli_args=['--ros-args', '--params-file', str(CONFIG)],
                        parameter_overrides=[Parameter('output_dir', value=str(tmp_path / 'b'))])
    try:
        block = yaml.safe_load(CONFIG.read_text())['mcap_recorder']['ros__parameters']
        cfg = node.config
        assert cfg.topics == tuple(block['topics']) == DEFAULT_TOPICS
        assert cfg.chunk_interval_s == block['chunk_interval_s']
        assert cfg.chunk_size_kb == block['chunk_size_kb'] and cfg.all is False
        assert node.bag_dir == (tmp_path / 'b').resolve()
    finally:
        node.close()
        node.destroy_node()
    assert (tmp_path / 'b' / 'metadata.yaml').is_file()


@pytest.mark.parametrize('field, value, match', [
    ('chunk_interval_s', 0.0, r'mcap_recorder.chunk_interval_s = 0.0 must be > 0'),
    ('compression', 'lz4', r'mcap_recorder.compression = .lz4. must be zstd or none'),
    ('split_size_mb', -1.0, r'split_size_mb = -1.0 must be >= 0'),
    ('topics', (), r'topics is empty and all is false'),
])
def test_bad_parameters_name_the_rule(field: str, value: object, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        RecorderConfig(**{field: value})  # type: ignore[arg-type]


def test_existing_output_dir_refused(context: Context, tmp_path: Path) -> None:
    (tmp_path / 'taken').mkdir()
    from los_mpc_guidance.errors import BagError
    with pytest.raises(BagError, match='exists already'):
        McapRecorder(context=context,
                     parameter_overrides=[Parameter('output_dir', value=str(tmp_path / 'taken'))])


def test_records_best_effort_publisher_in_process(context: Context, tmp_path: Path) -> None:
    """A best-effort publisher of a contract topic: the recorder weakens its QoS and records."""
    rec = McapRecorder(context=context, parameter_overrides=[
        Parameter('output_dir', value=str(tmp_path / 'ip')),
        Parameter('topics', value=['guidance/mu'])])
    pub_node = rclpy.create_node('pub', context=context)
    pub = pub_node.create_publisher(Float64, 'guidance/mu',
                                    QoSProfile(depth=10,
                                               reliability=ReliabilityPolicy.BEST_EFFORT))
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(rec)
    ex.add_node(pub_node)
    try:
        end = time.monotonic() + 10.0
        while time.monotonic() < end and pub.get_subscription_count() == 0:
            ex.spin_once(timeout_sec=0.05)
        assert pub.get_subscription_count() == 1, 'recorder never matched the publisher'
        sent = 0
        end = time.monotonic() + 10.0
        while time.monotonic() < end and rec.counts.get('/guidance/mu', 0) < 20:
            pub.publish(Float64(data=float(sent)))
            sent += 1
            ex.spin_once(timeout_sec=0.01)
        assert rec.counts['/guidance/mu'] >= 20
    finally:
        rec.close()
        ex.shutdown()
        pub_node.destroy_node()
        rec.destroy_node()
    bag = open_bag(tmp_path / 'ip', strict=True)
    info = bag.topics['/guidance/mu']
    assert info.offered_qos_profiles[0]['reliability'] == 'best_effort'
    values = [bag.decode(m).data for m in bag.messages()]
    assert values == sorted(values) and len(values) == info.count >= 20


def test_split_by_duration_in_process(context: Context, tmp_path: Path) -> None:
    from rosbags.rosbag2 import Reader as RosbagsReader
    rec = McapRecorder(context=context, parameter_overrides=[
        Parameter('output_dir', value=str(tmp_path / 'sp')),
        Parameter('topics', value=['guidance/delta']),
        Parameter('split_duration_s', value=0.4)])
    pub_node = rclpy.create_node('pub', context=context)
    pub = pub_node.create_publisher(Float64, 'guidance/delta', 10)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(rec)
    ex.add_node(pub_node)
    try:
        end = time.monotonic() + 10.0
        while time.monotonic() < end and pub.get_subscription_count() == 0:
            ex.spin_once(timeout_sec=0.05)
        assert pub.get_subscription_count() == 1
        t0 = time.monotonic()
        sent = 0
        while time.monotonic() - t0 < 1.5:
            pub.publish(Float64(data=float(sent)))
            sent += 1
            ex.spin_once(timeout_sec=0.01)
        end = time.monotonic() + 5.0
        while time.monotonic() < end and rec.counts.get('/guidance/delta', 0) < sent:
            ex.spin_once(timeout_sec=0.01)
    finally:
        rec.close()
        ex.shutdown()
        pub_node.destroy_node()
        rec.destroy_node()
    files = sorted((tmp_path / 'sp').glob('*.mcap'))
    assert len(files) >= 3                       # 1.5 s in files of 0.4 s
    with RosbagsReader(tmp_path / 'sp') as r:
        values = [float(i) for i in range(sent)]
        got = [float(struct.unpack('<d', raw[4:12])[0]) for _, _, raw in r.messages()]
    assert got == values
