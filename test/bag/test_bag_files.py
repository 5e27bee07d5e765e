"""Bag files without DDS: the writer's output read by rosbags, mcap and mcap-ros2-support; the
tolerant reader, recover, info/report/compare and their errors on damaged bags."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml
from conftest import F64_TYPE, GOLDEN, LIB, f64_cdr
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.rosbag2 import StoragePlugin, Writer as RosbagsWriter
from rosbags.typesys import Stores, get_typestore

from los_mpc_guidance.bag.reader import open_bag
from los_mpc_guidance.bag.recover import recover
from los_mpc_guidance.bag.writer import BagWriter
from los_mpc_guidance.core.metrics import METRIC_KEYS
from los_mpc_guidance.errors import (
    BagCorruptError, BagEmptyError, BagError, BagNotFoundError, BagTruncatedError)
from los_mpc_guidance.tools import bag_cli

TS = get_typestore(Stores.ROS2_JAZZY)
QOS = {'history': 'keep_last', 'depth': 10, 'reliability': 'reliable', 'durability': 'volatile',
       'deadline': {'sec': 9223372036, 'nsec': 854775807},
       'lifespan': {'sec': 9223372036, 'nsec': 854775807}, 'liveliness': 'automatic',
       'liveliness_lease_duration': {'sec': 9223372036, 'nsec': 854775807},
       'avoid_ros_namespace_conventions': False}


def tiny_bag(path: Path, n: int = 100, chunk_size: int = 64 * 1024, **kw: object) -> Path:
    """``n`` Float64 on /x at 100 Hz and one Odometry on /odom per 10 /x."""
    Odom = TS.types['nav_msgs/msg/Odometry']
    import numpy as np
    T = TS.types
    with BagWriter(path, chunk_size=chunk_size, **kw) as w:  # type: ignore[arg-type]
        w.add_topic('/x', F64_TYPE, [QOS])
        w.add_topic('/odom', 'nav_msgs/msg/Odometry', [QOS])
        for i in range(n):
            t = 10**9 + i * 10**7
            w.write('/x', t, f64_cdr(float(i)))
            if i % 10 == 0:
                odom = Odom(
                    header=T['std_msgs/msg/Header'](
                        stamp=T['builtin_interfaces/msg/Time'](sec=1, nanosec=i), frame_id='odom'),
                    child_frame_id='base_link',
                    pose=T['geometry_msgs/msg/PoseWithCovariance'](
                        pose=T['geometry_msgs/msg/Pose'](
                            position=T['geometry_msgs/msg/Point'](x=float(i), y=0.0, z=0.0),
                            orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0,
                                                                          w=1.0)),
                        covariance=np.zeros(36)),
                    twist=T['geometry_msgs/msg/TwistWithCovariance'](
                        twist=T['geometry_msgs/msg/Twist'](
                            linear=T['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0),
                            angular=T['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0)),
                        covariance=np.zeros(36)))
                w.write('/odom', t + 1, bytes(TS.serialize_cdr(odom, 'nav_msgs/msg/Odometry')))
    return path


# -- the writer's bags are real rosbag2 Jazzy bags ---------------------------------------------
def test_writer_bag_reads_with_rosbags(tmp_path: Path) -> None:
    bag = tiny_bag(tmp_path / 'b', n=100)
    with RosbagsReader(bag) as r:
        assert r.message_count == 110
        conns = {c.topic: c for c in r.connections}
        assert conns['/x'].msgtype == F64_TYPE and conns['/x'].msgcount == 100
        assert conns['/odom'].msgcount == 10
        assert conns['/x'].digest == TS.hash_rihs01(F64_TYPE)
        assert conns['/x'].ext.offered_qos_profiles[0].reliability.name == 'RELIABLE'
        values = [TS.deserialize_cdr(raw, c.msgtype).data
                  for c, _, raw in r.messages(connections=[conns['/x']])]
        assert values == [float(i) for i in range(100)]
        odom_x = [TS.deserialize_cdr(raw, c.msgtype).pose.pose.position.x
                  for c, _, raw in r.messages(connections=[conns['/odom']])]
        assert odom_x == [float(i) for i in range(0, 100, 10)]


def test_writer_bag_follows_rosbag2_mcap_profile(tmp_path: Path) -> None:
    bag = tiny_bag(tmp_path / 'b', n=300, chunk_size=1024)
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    assert meta['relative_file_paths'] == ['b_0.mcap']
    assert meta['message_count'] == 330
    assert meta['starting_time']['nanoseconds_since_epoch'] == 10**9
    assert meta['duration']['nanoseconds'] == 299 * 10**7     # last /x at 1 s + 2.99 s
    topics = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    assert topics['/x']['message_count'] == 300
    assert topics['/x']['topic_metadata']['type_description_hash'].startswith('RIHS01_')
    assert topics['/x']['topic_metadata']['offered_qos_profiles'][0]['reliability'] == 'reliable'
    with open(bag / 'b_0.mcap', 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == 330
        assert summary.statistics.chunk_count > 3          # small chunks
        assert all(c.compression == 'zstd' for c in summary.chunk_indexes)
        schemas = {s.name: s for s in summary.schemas.values()}
        assert schemas['nav_msgs/msg/Odometry'].encoding == 'ros2msg'
        text = schemas['nav_msgs/msg/Odometry'].data.decode()
        for dep in ('MSG: std_msgs/Header', 'MSG: geometry_msgs/PoseWithCovariance',
                    'MSG: geometry_msgs/Quaternion', 'MSG: builtin_interfaces/Time'):
            assert dep in text
        for ch in summary.channels.values():
            assert ch.message_encoding == 'cdr'
            assert yaml.safe_load(ch.metadata['offered_qos_profiles'])[0]['depth'] == 10
            assert ch.metadata['topic_type_hash'] == TS.hash_rihs01(
                summary.schemas[ch.schema_id].name)
        assert any(m.name == 'rosbag2' for m in reader.iter_metadata())
        decoded = [(ch.topic, msg) for _, ch, _, msg in reader.iter_decoded_messages()]
    xs = [m.data for t, m in decoded if t == '/x']
    assert xs == [float(i) for i in range(300)]
    assert [m.pose.pose.position.x for t, m in decoded if t == '/odom'] == \
        [float(i) for i in range(0, 300, 10)]


def test_rclpy_serialized_bytes_round_trip(tmp_path: Path) -> None:
    """rclpy serialize_message bytes are what the recorder writes: they read back everywhere."""
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message, serialize_message
    msg = Odometry()
    msg.header.frame_id = 'odom'
    msg.pose.pose.position.x = 3.25
    msg.twist.twist.angular.z = -0.5
    with BagWriter(tmp_path / 'r') as w:
        w.add_topic('/odom', 'nav_msgs/msg/Odometry')
        w.write('/odom', 5, serialize_message(msg))
    bag = open_bag(tmp_path / 'r')
    raw = next(bag.messages())
    assert deserialize_message(raw.data, Odometry) == msg
    decoded = bag.decode(raw)
    assert decoded.pose.pose.position.x == 3.25 and decoded.twist.twist.angular.z == -0.5


def test_split_by_size_and_duration(tmp_path: Path) -> None:
    by_size = tiny_bag(tmp_path / 's', n=2000, chunk_size=1024, split_size=8 * 1024)
    files = sorted(p.name for p in by_size.glob('*.mcap'))
    assert len(files) >= 3
    with RosbagsReader(by_size) as r:
        assert r.message_count == 2200
        assert sum(c.msgcount for c in r.connections) == 2200
    meta = yaml.safe_load((by_size / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['relative_file_paths'] == sorted(files, key=lambda n: int(n[2:-5]))
    assert sum(f['message_count'] for f in meta['files']) == 2200
    by_time = tiny_bag(tmp_path / 'd', n=1000, split_duration_ns=2 * 10**9)   # 10 s of /x
    assert len(list(by_time.glob('*.mcap'))) == 5
    bag = open_bag(by_time)
    assert bag.message_count == 1100 and not bag.problems
    assert [m.log_time for m in bag.messages(['/x'])] == [10**9 + i * 10**7 for i in range(1000)]


def test_writer_refuses_existing_dir_and_unknown_topic(tmp_path: Path) -> None:
    (tmp_path / 'e').mkdir()
    with pytest.raises(BagError, match='exists already'):
        BagWriter(tmp_path / 'e').open()
    w = BagWriter(tmp_path / 'n')
    w.open()
    with pytest.raises(BagError, match='was not added'):
        w.write('/nope', 1, b'')
    with pytest.raises(BagError, match='unknown'):
        w.add_topic('/c', 'no_such_pkg/msg/Thing')
    w.add_topic('/x', F64_TYPE)
    with pytest.raises(BagError, match='cannot add it as'):
        w.add_topic('/x', 'std_msgs/msg/String')
    w.close()


# -- the reader on other writers' bags --------------------------------------------------------
def test_reader_reads_rosbags_writer_bag(tmp_path: Path) -> None:
    path = tmp_path / 'rb'
    F64 = TS.types[F64_TYPE]
    with RosbagsWriter(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection('/y', F64_TYPE, typestore=TS)
        for i in range(50):
            w.write(c, 2 * 10**9 + i * 10**8, TS.serialize_cdr(F64(data=i * 0.5), F64_TYPE))
    bag = open_bag(path)
    assert not bag.problems
    assert bag.topics['/y'].count == 50 and bag.topics['/y'].typename == F64_TYPE
    assert bag.topics['/y'].rate_hz == pytest.approx(10.0)
    assert [bag.decode(m).data for m in bag.messages()] == [i * 0.5 for i in range(50)]


def test_golden_bag_known_counts() -> None:
    import make_golden_bag as golden  # test/data on sys.path via the fixture below
    bag = open_bag(GOLDEN, strict=True)
    assert {t: i.count for t, i in bag.topics.items()} == golden.COUNTS
    assert {t: i.typename for t, i in bag.topics.items()} == golden.TYPES
    assert bag.start_ns == golden.T0_NS
    assert bag.topics['/odom'].rate_hz == pytest.approx(10.0, rel=1e-6)
    assert bag.topics['/guidance/mu'].rate_hz == pytest.approx(1.0, rel=1e-6)
    xs = [bag.decode(m).pose.pose.position.x for m in bag.messages(['/odom'])]
    assert xs == [float(i) for i in range(200)]
    with RosbagsReader(GOLDEN) as r:
        assert r.message_count == sum(golden.COUNTS.values())


@pytest.fixture(autouse=True)
def _golden_module_path(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(GOLDEN.parent))


def test_golden_bag_is_what_its_script_writes(tmp_path: Path) -> None:
    import make_golden_bag as golden
    fresh = golden.build(tmp_path / 'golden_bag')
    a, b = open_bag(GOLDEN), open_bag(fresh)
    assert [(m.topic, m.log_time, m.data) for m in a.messages()] == \
        [(m.topic, m.log_time, m.data) for m in b.messages()]


# -- damaged bags: clear errors, keep what can be read -----------------------------------------
def _killed_copy(tmp_path: Path, keep_fraction: float) -> tuple[Path, int]:
    """A bag dir whose MCAP is cut like a kill -9 (no summary, no metadata.yaml)."""
    src = tiny_bag(tmp_path / 'src', n=2000, chunk_size=2048)
    data = (src / 'src_0.mcap').read_bytes()
    dst = tmp_path / 'k'
    dst.mkdir()
    (dst / 'k_0.mcap').write_bytes(data[:int(len(data) * keep_fraction)])
    return dst, len(data)


def test_truncated_bag_keeps_complete_chunks(tmp_path: Path) -> None:
    bag_dir, _ = _killed_copy(tmp_path, 0.6)
    bag = open_bag(bag_dir)
    assert isinstance(bag.problems[0], BagTruncatedError)
    assert 'truncated at byte' in str(bag.problems[0]) and 'k_0.mcap' in str(bag.problems[0])
    xs = [bag.decode(m).data for m in bag.messages(['/x'])]
    # a prefix of what was written, chunk-aligned: nothing lost before the cut
    assert 500 < len(xs) < 2000 and xs == [float(i) for i in range(len(xs))]
    assert bag.scans[0].chunks >= 5
    with pytest.raises(BagTruncatedError):
        open_bag(bag_dir, strict=True)


def test_recover_restores_a_valid_bag(tmp_path: Path) -> None:
    bag_dir, _ = _killed_copy(tmp_path, 0.6)
    before = [m.data for m in open_bag(bag_dir).messages()]
    report = recover(bag_dir)
    assert report.messages == len(before) and report.metadata == bag_dir / 'metadata.yaml'
    assert (bag_dir / 'k_0.mcap.orig').is_file()            # the original is kept
    bag = open_bag(bag_dir, strict=True)                     # no problem left
    assert [m.data for m in bag.messages()] == before
    with RosbagsReader(bag_dir) as r:                        # and rosbags agrees
        assert r.message_count == len(before)
        assert {c.topic for c in r.connections} == {'/x', '/odom'}
    with open(bag_dir / 'k_0.mcap', 'rb') as f:
        s = make_reader(f).get_summary()
        assert s is not None and s.statistics.message_count == len(before)
    again = recover(bag_dir)                                 # idempotent on a good bag
    assert not any(f.rewritten for f in again.files)


def test_recover_single_mcap_file(tmp_path: Path) -> None:
    bag_dir, _ = _killed_copy(tmp_path, 0.5)
    loose = tmp_path / 'loose.mcap'
    shutil.copy(bag_dir / 'k_0.mcap', loose)
    n = open_bag(loose).message_count
    report = recover(loose, backup=False)
    assert report.bag_dir is None and report.messages == n
    assert not open_bag(loose).problems


def test_corrupt_chunk_is_skipped_and_the_others_kept(tmp_path: Path) -> None:
    src = tiny_bag(tmp_path / 'src', n=2000, chunk_size=2048)
    data = bytearray((src / 'src_0.mcap').read_bytes())
    with open(src / 'src_0.mcap', 'rb') as f:
        idx = make_reader(f).get_summary().chunk_indexes
    victim = idx[len(idx) // 2]
    mid = victim.chunk_start_offset + victim.chunk_length // 2
    data[mid:mid + 8] = b'\xff' * 8
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(bytes(data))
    bag = open_bag(bad)
    assert isinstance(bag.problems[0], BagCorruptError)
    assert 'is corrupt' in str(bag.problems[0]) and 'bad.mcap' in str(bag.problems[0])
    xs = [bag.decode(m).data for m in bag.messages(['/x'])]
    lost = sorted(set(float(i) for i in range(2000)) - set(xs))
    # one chunk's messages are gone, contiguous, from the middle; all others are there
    assert xs == sorted(xs) and xs[0] == 0.0 and xs[-1] == 1999.0
    assert 0 < len(lost) < 200 and lost == [lost[0] + i for i in range(len(lost))]
    report = recover(bad)
    assert report.files[0].rewritten and report.messages == bag.message_count
    again = open_bag(bad, strict=True)
    assert [again.decode(m).data for m in again.messages(['/x'])] == xs


def _unusable(tmp_path: Path, kind: str) -> Path:
    if kind == 'missing':
        return tmp_path / 'missing'
    if kind == 'emptydir':
        (tmp_path / 'emptydir').mkdir()
        return tmp_path / 'emptydir'
    if kind == 'zero':
        (tmp_path / 'zero.mcap').write_bytes(b'')
        return tmp_path / 'zero.mcap'
    (tmp_path / 'junk.mcap').write_bytes(b'this is not an mcap file at all')
    return tmp_path / 'junk.mcap'


@pytest.mark.parametrize('kind, error, match', [
    ('missing', BagNotFoundError, 'no such bag'),
    ('emptydir', BagNotFoundError, 'no .mcap'),
    ('zero', BagEmptyError, r'zero.mcap: file is empty \(0 bytes\)'),
    ('junk', BagCorruptError, 'junk.mcap: not an MCAP file'),
])
def test_unusable_bags_raise_named_errors(tmp_path: Path, kind: str, error: type,
                                          match: str) -> None:
    with pytest.raises(error, match=match):
        open_bag(_unusable(tmp_path, kind))


def test_header_only_and_bad_metadata(tmp_path: Path) -> None:
    src = tiny_bag(tmp_path / 'src', n=10)
    head = tmp_path / 'head.mcap'
    head.write_bytes((src / 'src_0.mcap').read_bytes()[:30])
    with pytest.raises(BagEmptyError, match='no readable message'):
        open_bag(head)
    (src / 'metadata.yaml').write_text('rosbag2_bagfile_information: [unbalanced')
    with pytest.raises(BagCorruptError, match='metadata.yaml: not valid YAML'):
        open_bag(src)


# -- the CLI ---------------------------------------------------------------------------------
def test_cli_info_golden(capsys: pytest.CaptureFixture[str]) -> None:
    assert bag_cli.main(['info', str(GOLDEN)]) == 0
    out = capsys.readouterr().out
    assert 'Messages:          1280' in out
    assert '/guidance/mu_bounds' in out and 'std_msgs/msg/Float64MultiArray' in out
    assert 'Duration:          19.900005000s' in out
    assert bag_cli.main(['info', str(GOLDEN), '--json']) == 0
    info = json.loads(capsys.readouterr().out)
    odom = next(t for t in info['topics'] if t['name'] == '/odom')
    assert odom['count'] == 200 and odom['rate_hz'] == pytest.approx(10.0)


def test_cli_errors_exit_2_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                         ) -> None:
    assert bag_cli.main(['info', str(tmp_path / 'nothing')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('los_mpc_bag: error: ') and 'nothing' in err[0]
    bag_dir, _ = _killed_copy(tmp_path, 0.5)
    assert bag_cli.main(['info', str(bag_dir)]) == 2
    cap = capsys.readouterr()
    assert 'Topic: /x' in cap.out                             # what could be read is shown
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and 'truncated' in lines[0] and 'los_mpc_bag recover' in lines[0]
    assert bag_cli.main(['recover', str(bag_dir)]) == 0
    assert 'rewritten' in capsys.readouterr().out
    assert bag_cli.main(['info', str(bag_dir)]) == 0


def test_installed_cli_exit_code(tmp_path: Path) -> None:
    exe = LIB / 'los_mpc_bag'
    if not exe.exists():
        pytest.fail(f'{exe} missing: run scripts/setup.sh')
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'\x00' * 100)
    r = subprocess.run([str(exe), 'report', str(junk), '--out', str(tmp_path / 'o')],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.strip() == f'los_mpc_bag: error: {junk}: not an MCAP file (bad magic bytes)'


def test_cli_report_golden(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'rep'
    assert bag_cli.main(['report', str(GOLDEN), '--out', str(out)]) == 0
    text = capsys.readouterr().out
    metrics = json.loads((out / 'metrics.json').read_text())
    assert list(metrics) == ['runs'] and list(metrics['runs']) == ['golden_bag']
    m = metrics['runs']['golden_bag']
    assert tuple(m) == METRIC_KEYS
    assert m['settling_time_0.05_s'] == pytest.approx(10.6, abs=1e-3)
    assert m['constraint_violations_at_samples'] == 1
    assert m['constraint_violations_at_steps'] == 0
    assert m['mpc_solve_ms_median'] == pytest.approx(14.5)
    assert m['mpc_solve_ms_max'] == pytest.approx(24.0)
    assert m['delta_max_m'] == pytest.approx(25.0) and m['overshoot_m'] == 0.0
    for name in ('cross_track_error', 'delta', 'mu', 'commands', 'solve_times', 'path'):
        png = out / f'{name}.png'
        assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and str(png) in text
    assert 'deadline misses 1' in text and 'fallbacks 1' in text
    assert 'constraint violations at samples (mu outside [low, high] of its tick): 1' in text
    assert 'settled (|y| < 0.05 m to the end) from 10.60 s' in text
    assert bag_cli.main(['plot', str(GOLDEN), '--out', str(tmp_path / 'p')]) == 0   # alias
    assert (tmp_path / 'p' / 'mu.png').is_file()


def test_report_metrics_match_core_run_metrics(tmp_path: Path) -> None:
    """metrics.json values are core.metrics.run_metrics of the series read with rosbags."""
    from los_mpc_guidance.core.metrics import run_metrics
    assert bag_cli.main(['report', str(GOLDEN), '--out', str(tmp_path)]) == 0
    got = json.loads((tmp_path / 'metrics.json').read_text())['runs']['golden_bag']
    t, y, d = [], [], []
    with RosbagsReader(GOLDEN) as r:
        t0 = r.start_time
        for c, ts, raw in r.messages():
            if c.topic == '/guidance/cross_track_error':
                t.append((ts - t0) * 1e-9)
                y.append(TS.deserialize_cdr(raw, c.msgtype).data)
            elif c.topic == '/guidance/delta':
                d.append(TS.deserialize_cdr(raw, c.msgtype).data)
    want = run_metrics(t, y, d, 1, 0, [5.0 + k for k in range(20)], got['wall_time_s'])
    assert got == pytest.approx(want)


def test_cli_compare(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import make_golden_bag as golden
    other = golden.build(tmp_path / 'other')
    out = tmp_path / 'cmp'
    assert bag_cli.main(['compare', str(GOLDEN), str(other), '--out', str(out),
                         '--names', 'mpc', 'constant']) == 0
    text = capsys.readouterr().out
    assert '| mpc |' in text and '| constant |' in text
    assert (out / 'compare.png').read_bytes()[:4] == b'\x89PNG'
    runs = json.loads((out / 'metrics.json').read_text())['runs']
    assert set(runs) == {'mpc', 'constant'} and tuple(runs['mpc']) == METRIC_KEYS


def test_report_on_bag_without_guidance_topics(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    bag = tiny_bag(tmp_path / 'plain', n=20)
    assert bag_cli.main(['report', str(bag), '--out', str(tmp_path / 'o')]) == 2
    assert 'holds none of the guidance topics' in capsys.readouterr().err


def test_report_on_truncated_run_keeps_what_it_can(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    data = (GOLDEN / 'golden_bag_0.mcap').read_bytes()
    cut = tmp_path / 'cut'
    cut.mkdir()
    (cut / 'cut_0.mcap').write_bytes(data[:len(data) // 2])
    assert bag_cli.main(['report', str(cut), '--out', str(tmp_path / 'o')]) == 2
    cap = capsys.readouterr()
    assert 'truncated' in cap.err and (tmp_path / 'o' / 'cross_track_error.png').is_file()
    m = json.loads((tmp_path / 'o' / 'metrics.json').read_text())['runs']['cut']
    assert tuple(m) == METRIC_KEYS and m['delta_max_m'] == pytest.approx(25.0)
    assert open_bag(cut).message_count < 1280


def test_progress_is_reported_on_scans_and_reads(tmp_path: Path) -> None:
    import io

    from los_mpc_guidance.progress import ProgressBar
    bag_path = tiny_bag(tmp_path / 'p', n=3000, chunk_size=2048)
    calls: list[tuple[str, float, float]] = []

    def recorder(label: str) -> object:
        def show(done: float, total: float) -> None:
            calls.append((label, done, total))
        return show
    bag = open_bag(bag_path, progress=recorder('scan'))
    for _ in bag.messages(progress=recorder('read')):
        pass
    for label in ('scan', 'read'):
        seen = [(d, t) for name, d, t in calls if name == label]
        assert len(seen) >= bag.scans[0].chunks, label
        assert [d for d, _ in seen] == sorted(d for d, _ in seen), label  # monotonic
        assert seen[-1][0] == seen[-1][1] > 0, label                       # reaches the end
    # the display: a tqdm bar on a terminal, nothing when stderr is not one
    out = io.StringIO()
    ProgressBar('reading', unit='MB', scale=1e-6, stream=out, enabled=True)(3e6, 3e6)
    assert 'reading' in out.getvalue() and '100%' in out.getvalue()
    quiet = io.StringIO()   # StringIO.isatty() is False: no display
    ProgressBar('reading', unit='MB', scale=1e-6, stream=quiet)(3e6, 3e6)
    assert quiet.getvalue() == ''


def test_missing_split_file_is_reported_and_the_rest_read(tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]
                                                          ) -> None:
    bag_path = tiny_bag(tmp_path / 's', n=2000, chunk_size=1024, split_size=8 * 1024)
    files = sorted(bag_path.glob('*.mcap'))
    gone = bag_path / 's_1.mcap'
    kept = open_bag(bag_path).message_count - open_bag(gone).message_count
    gone.unlink()
    bag = open_bag(bag_path)
    assert bag.message_count == kept and len(bag.files) == len(files) - 1
    assert isinstance(bag.problems[-1], BagNotFoundError)
    assert bag_cli.main(['info', str(bag_path)]) == 2
    assert 's_1.mcap: listed in metadata.yaml but missing' in capsys.readouterr().err


def test_cli_bad_usage_exits_1(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        bag_cli.main(['report', str(GOLDEN)])          # --out missing
    assert exc.value.code == 1
    assert '--out' in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        bag_cli.main(['frobnicate'])
    assert exc.value.code == 1


def test_compare_and_replay_on_damaged_bags(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    data = (GOLDEN / 'golden_bag_0.mcap').read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:len(data) * 2 // 3])
    out = tmp_path / 'cmp'
    assert bag_cli.main(['compare', str(GOLDEN), str(cut), '--out', str(out)]) == 2
    cap = capsys.readouterr()
    assert '| golden_bag |' in cap.out and '| cut |' in cap.out      # both runs compared
    assert (out / 'compare.png').is_file()
    assert cap.err.count('los_mpc_bag: error:') == 1 and 'cut.mcap: truncated' in cap.err
    assert bag_cli.main(['replay', str(tmp_path / 'nope')]) == 2
    assert capsys.readouterr().err.strip() == \
        f'los_mpc_bag: error: {tmp_path / "nope"}: no such bag (file or directory)'


def test_types_from_installed_msg_files(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                        ) -> None:
    """A type outside the Jazzy store (all: true may meet one) is read from share/<pkg>/msg."""
    from los_mpc_guidance.bag import types as bagtypes
    msg_dir = tmp_path / 'share' / 'lmg_test_msgs' / 'msg'
    msg_dir.mkdir(parents=True)
    (msg_dir / 'Sample.msg').write_text('std_msgs/Header header\nfloat64[3] value\n'
                                        'lmg_test_msgs/Inner inner\n')
    (msg_dir / 'Inner.msg').write_text('string label\n')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    text = bagtypes.msgdef('lmg_test_msgs/msg/Sample')
    assert 'MSG: lmg_test_msgs/Inner' in text and 'MSG: std_msgs/Header' in text
    assert bagtypes.rihs01('lmg_test_msgs/msg/Sample').startswith('RIHS01_')
    with pytest.raises(BagError, match='no_such_pkg/msg/Thing is unknown'):
        bagtypes.msgdef('no_such_pkg/msg/Thing')


def test_chunks_closed_by_size_reach_the_file_without_flush(tmp_path: Path) -> None:
    """What kill -9 would leave: every chunk closed so far is in the file, no flush needed."""
    w = BagWriter(tmp_path / 'live', chunk_size=1024, chunk_interval_s=0.0)
    w.open()
    w.add_topic('/x', F64_TYPE)
    for i in range(500):
        w.write('/x', i, f64_cdr(float(i)))
    bag = open_bag(w.files[0])                    # the writer is still open
    assert isinstance(bag.problems[0], BagTruncatedError)
    xs = [bag.decode(m).data for m in bag.messages()]
    assert 400 <= len(xs) < 500 and xs == [float(i) for i in range(len(xs))]
    w.close()
    assert open_bag(tmp_path / 'live', strict=True).message_count == 500


def test_sqlite3_bag_is_refused_clearly(tmp_path: Path) -> None:
    path = tmp_path / 'db'
    with RosbagsWriter(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as w:
        c = w.add_connection('/y', F64_TYPE, typestore=TS)
        w.write(c, 1, TS.serialize_cdr(TS.types[F64_TYPE](data=1.0), F64_TYPE))
    with pytest.raises(BagError, match="storage 'sqlite3' is not supported"):
        open_bag(path)


def test_bag_info_exits_2_on_what_it_cannot_read(tmp_path: Path) -> None:
    """The installed ``los_mpc_bag info`` (what a shell or ros2 run sees): a sqlite3 bag and a
    missing folder exit 2 with one line naming the path and why, and print no table."""
    db = tmp_path / 'db'
    with RosbagsWriter(db, version=9, storage_plugin=StoragePlugin.SQLITE3) as w:
        c = w.add_connection('/y', F64_TYPE, typestore=TS)
        w.write(c, 1, TS.serialize_cdr(TS.types[F64_TYPE](data=1.0), F64_TYPE))
    for path, why in ((db, "storage 'sqlite3' is not supported (MCAP bags only"),
                      (tmp_path / 'nope', 'no such bag (file or directory)')):
        for extra in ([], ['--json']):
            out = subprocess.run([str(LIB / 'los_mpc_bag'), 'info', str(path), *extra],
                                 capture_output=True, text=True, timeout=120)
            assert out.returncode == 2, (path, extra, out.stdout, out.stderr)
            assert out.stdout == ''
            lines = out.stderr.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith(f'los_mpc_bag: error: {path}: {why}')


def test_report_namespaces(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / 'two'
    with BagWriter(path) as w:
        for ns, y0 in (('/vessel1', 1.0), ('/vessel2', 3.0)):
            w.add_topic(f'{ns}/guidance/cross_track_error', F64_TYPE)
            for i in range(50):
                w.write(f'{ns}/guidance/cross_track_error', i * 10**8, f64_cdr(y0 * 0.9 ** i))
    assert bag_cli.main(['report', str(path), '--out', str(tmp_path / 'a')]) == 2
    assert 'several topics end in guidance/cross_track_error' in capsys.readouterr().err
    assert bag_cli.main(['report', str(path), '--out', str(tmp_path / 'b'), '--ns',
                         'vessel2']) == 0
    assert 'y(0) = 3.000 m' in capsys.readouterr().out


def test_path_png_is_framed_on_the_track_not_on_the_route() -> None:
    """A 16-m track beside a 100-m route: path.png's frame is the track (and the MPC's
    predictions) padded by 10 % of its larger side, at least 1 m; the route is cut at it."""
    import numpy as np
    from los_mpc_guidance.tools.bag_report import track_frame
    track = np.column_stack([np.linspace(0.0, 14.0, 50), np.linspace(-4.0, -0.2, 50)])
    pred = [np.array([[14.0, -0.2], [16.0, -0.1]])]
    (x0, x1), (y0, y1) = track_frame(track, pred)
    assert (x0, x1, y0, y1) == pytest.approx((-1.6, 17.6, -5.6, 1.5))
    # a vessel holding station: the pad is 1 m, not 0
    (x0, x1), (y0, y1) = track_frame(np.array([[2.0, 3.0], [2.0, 3.0]]))
    assert (x0, x1, y0, y1) == pytest.approx((1.0, 3.0, 2.0, 4.0))
