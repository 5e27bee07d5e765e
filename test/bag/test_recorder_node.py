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


class _Announcements:
    """Every ``stack/ready`` announcement of the recorder, with a check run as each arrives."""

    def __init__(self, node: rclpy.node.Node, on_each: object = None) -> None:
        from rclpy.qos import DurabilityPolicy, HistoryPolicy
        from std_msgs.msg import String

        from los_mpc_guidance import contract
        self.items: list[contract.Ready] = []
        self.on_each = on_each
        qos = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,  # all writers: deep
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(String, contract.READY, self._on, qos)

    def _on(self, msg: object) -> None:
        from los_mpc_guidance import contract
        r = contract.parse_ready(msg.data)  # type: ignore[attr-defined]
        assert r is not None, msg
        self.items.append(r)
        if callable(self.on_each):
            self.on_each(r)


@pytest.mark.parametrize('reliability', [ReliabilityPolicy.RELIABLE,
                                         ReliabilityPolicy.BEST_EFFORT])
def test_late_publisher_is_waited_for(context: Context, tmp_path: Path,
                                      reliability: ReliabilityPolicy) -> None:
    """The recorder announces a late publisher's node as matched only once its subscription has
    matched it: a message published the moment the announcement arrives is in the bag. A
    best-effort one (re-subscription) makes the recorder announce ``waiting`` first."""
    rec = McapRecorder(context=context, parameter_overrides=[
        Parameter('output_dir', value=str(tmp_path / 'late')),
        Parameter('topics', value=['guidance/delta', 'guidance/mu'])])
    watcher = rclpy.create_node('watcher', context=context)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(rec)
    ex.add_node(watcher)
    late = rclpy.create_node('late_pub', context=context)
    state: dict[str, object] = {'pub': None, 'sent': 0}

    def on_each(r: object) -> None:
        sub = rec._recorded['/guidance/delta'].sub   # the invariant checked
        if r.ready and 'late_pub' in r.matched:      # type: ignore[attr-defined]
            assert sub.get_publisher_count() >= 1, 'announced a match the reader lacks'
            if state['pub'] is not None and state['sent'] == 0:
                state['pub'].publish(Float64(data=42.0))  # type: ignore[attr-defined]
                state['sent'] = 1
    ann = _Announcements(watcher, on_each)
    try:
        end = time.monotonic() + 10.0
        while time.monotonic() < end and not ann.items:
            ex.spin_once(timeout_sec=0.05)
        assert ann.items and ann.items[0].ready and ann.items[0].matched == ()
        state['pub'] = late.create_publisher(Float64, 'guidance/delta',
                                             QoSProfile(depth=10, reliability=reliability))
        ex.add_node(late)
        end = time.monotonic() + 15.0
        while time.monotonic() < end and not (state['sent'] and
                                              rec.counts.get('/guidance/delta', 0) >= 1):
            ex.spin_once(timeout_sec=0.05)
        assert state['sent'] == 1, f'never announced late_pub as matched: {ann.items}'
        assert rec.counts['/guidance/delta'] == 1
        assert ann.items[-1].ready and ann.items[-1].matched == ('late_pub',)
        if reliability == ReliabilityPolicy.BEST_EFFORT:   # re-subscribed, the old one gone
            delta = rec._recorded['/guidance/delta']
            assert not delta.reliable and delta.old_sub is None
    finally:
        rec.close()
        ex.shutdown()
        late.destroy_node()
        watcher.destroy_node()
        rec.destroy_node()
    bag = open_bag(tmp_path / 'late', strict=True)
    assert [bag.decode(m).data for m in bag.messages(['/guidance/delta'])] == [42.0]


def test_overflowing_reader_history_is_counted_as_lost(context: Context, tmp_path: Path) -> None:
    """A recorder slower than the stream (depth 1, not spun while a burst is published): what
    the reader's history overwrote is counted from the publisher's sequence numbers, logged
    and stored in metadata.yaml - received + lost = published."""
    rec = McapRecorder(context=context, parameter_overrides=[
        Parameter('output_dir', value=str(tmp_path / 'lost')),
        Parameter('topics', value=['guidance/mu']), Parameter('qos_depth', value=1)])
    pub_node = rclpy.create_node('pub', context=context)
    pub = pub_node.create_publisher(Float64, 'guidance/mu', QoSProfile(depth=1000))
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(rec)
    ex.add_node(pub_node)
    sent = 0
    try:
        end = time.monotonic() + 10.0
        while time.monotonic() < end and not rec._recorded['/guidance/mu'].single_publisher:
            ex.spin_once(timeout_sec=0.05)
        pub.publish(Float64(data=0.0))
        sent = 1
        end = time.monotonic() + 10.0
        while time.monotonic() < end and rec.counts['/guidance/mu'] < 1:
            ex.spin_once(timeout_sec=0.05)
        for _ in range(10):                 # bursts of 50, a few callbacks in between
            for _ in range(50):
                pub.publish(Float64(data=float(sent)))
                sent += 1
            for _ in range(3):
                ex.spin_once(timeout_sec=0.05)
        pub.publish(Float64(data=float(sent)))
        sent += 1
        end = time.monotonic() + 10.0
        while time.monotonic() < end and (rec.counts['/guidance/mu'] +
                                          rec.lost['/guidance/mu']) < sent:
            ex.spin_once(timeout_sec=0.05)
        got, lost = rec.counts['/guidance/mu'], rec.lost['/guidance/mu']
        assert lost > 0 and got + lost == sent, (got, lost, sent)
    finally:
        rec.close()
        ex.shutdown()
        pub_node.destroy_node()
        rec.destroy_node()
    meta = yaml.safe_load((tmp_path / 'lost' / 'metadata.yaml').read_text())
    custom = meta['rosbag2_bagfile_information']['custom_data']
    assert int(custom['lost./guidance/mu']) == lost
