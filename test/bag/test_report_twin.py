"""The end of a run in one process: a bag's messages kept by the scan are the messages read from
its files again; the twin check on the compiled engine where it finds the run bit-identical,
else the reference decides; ``los_mpc_bag report --twin`` (report, audit and twin in one read
of the bag) and its exit codes. No DDS: the bag is written from a headless twin."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import F64_TYPE, GOLDEN, REPO, f64_cdr
from rosbags.typesys import Stores, get_typestore

from los_mpc_guidance.bag import reader as bag_reader
from los_mpc_guidance.bag.reader import open_bag
from los_mpc_guidance.bag.writer import BagWriter
from los_mpc_guidance.core.simulation import SimResult, simulate
from los_mpc_guidance.tools import bag_cli, twin_check
from los_mpc_guidance.tools.twin import twin_config

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
CONFIG = REPO / 'config' / 'guidance.yaml'
SIM_S = 3.0
MULTI = 'std_msgs/msg/Float64MultiArray'


def _raw(bag: object) -> list[tuple[str, int, int, bytes]]:
    return [(m.topic, m.log_time, m.publish_time, m.data) for m in bag.messages()]  # type: ignore[attr-defined]


def test_kept_messages_are_the_files_messages(tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    """Kept or read again: the same messages in the same order, for a whole bag, a topic
    filter and a bag cut like a kill -9; a bag above the limit is read from its files."""
    cut = tmp_path / 'cut'
    shutil.copytree(GOLDEN, cut)
    mcap = next(cut.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:int(len(data) * 0.6)])
    (cut / 'metadata.yaml').unlink()
    for path in (GOLDEN, cut):
        kept, again = open_bag(path, keep_messages=True), open_bag(path)
        assert kept._kept is not None and again._kept is None
        assert _raw(kept) == _raw(again) and len(_raw(kept)) == kept.message_count > 100
        topic = sorted(kept.topics)[0]
        assert [m.data for m in kept.messages([topic])] == \
            [m.data for m in again.messages([topic])]
        assert [str(p) for p in kept.problems] == [str(p) for p in again.problems]
    monkeypatch.setattr(bag_reader, 'KEEP_LIMIT_BYTES', 1000)
    big = open_bag(GOLDEN, keep_messages=True)
    assert big._kept is None and _raw(big) == _raw(open_bag(GOLDEN))


@pytest.fixture(scope='module')
def twin() -> SimResult:
    return simulate(twin_config([CONFIG], SIM_S))


def _odom(t_ns: int, x_enu: float, y_enu: float) -> bytes:
    msg = T['nav_msgs/msg/Odometry'](
        header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
            sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id='odom'),
        child_frame_id='base_link',
        pose=T['geometry_msgs/msg/PoseWithCovariance'](pose=T['geometry_msgs/msg/Pose'](
            position=T['geometry_msgs/msg/Point'](x=x_enu, y=y_enu, z=0.0),
            orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0)),
            covariance=np.zeros(36)),
        twist=T['geometry_msgs/msg/TwistWithCovariance'](twist=T['geometry_msgs/msg/Twist'](
            linear=T['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0),
            angular=T['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0)),
            covariance=np.zeros(36)))
    return bytes(TS.serialize_cdr(msg, 'nav_msgs/msg/Odometry'))


def _multi(values: list[float]) -> bytes:
    msg = T[MULTI](layout=T['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0),
                   data=np.array(values, dtype=np.float64))
    return bytes(TS.serialize_cdr(msg, MULTI))


def _bag_of(twin: SimResult, path: Path, mu_bump: float = 0.0) -> Path:
    """The twin as a run's bag: odometry at every instant (ENU: x = NED east, y = NED north),
    the stamped mu at every tick (``mu_bump`` added to the last), mu on its Float64 topic."""
    with BagWriter(path) as w:
        w.add_topic('/odom', 'nav_msgs/msg/Odometry')
        w.add_topic('/guidance/mu_stamped', MULTI)
        w.add_topic('/guidance/mu', F64_TYPE)
        for ti, xn, ye in zip(twin.t, twin.x, twin.y_ned):
            ns = int(round(ti * 1e9))
            w.write('/odom', ns, _odom(ns, float(ye), float(xn)))
        n = len(twin.sample_t)
        for k, (ts, mu) in enumerate(zip(twin.sample_t, twin.sample_mu)):
            ns = int(round(ts * 1e9))
            value = float(mu) + (mu_bump if k == n - 1 else 0.0)
            w.write('/guidance/mu_stamped', ns, _multi([float(ts), value]))
            w.write('/guidance/mu', ns, f64_cdr(value))
    return path


def test_the_compiled_twin_answers_a_bit_identical_run(twin: SimResult, tmp_path: Path) -> None:
    bag = open_bag(_bag_of(twin, tmp_path / 'same'), keep_messages=True)
    result, engine = twin_check.check_twin(bag, [CONFIG], SIM_S)
    assert engine == 'compiled' and result.identical and result.equal
    assert result.odometry == len(twin.t) and result.ticks == len(twin.sample_t)
    ref, engine = twin_check.check_twin(bag, [CONFIG], SIM_S, engine='reference')
    assert engine == 'reference' and ref == result


def test_a_run_off_by_one_ulp_is_decided_by_the_reference(twin: SimResult,
                                                          tmp_path: Path) -> None:
    """The last tick's mu one ulp off: the compiled twin does not find it identical, the
    reference twin decides (within the tolerance, not bit-identical)."""
    last = float(twin.sample_mu[-1])
    bag = open_bag(_bag_of(twin, tmp_path / 'ulp', np.spacing(last)), keep_messages=True)
    result, engine = twin_check.check_twin(bag, [CONFIG], SIM_S)
    assert engine == 'reference' and result.equal and not result.identical
    assert result.max_dmu == abs(np.spacing(last))
    with pytest.raises(ValueError, match="twin engine = 'fast' must be one of"):
        twin_check.check_twin(bag, [CONFIG], SIM_S, engine='fast')


def test_report_twin_in_one_process_and_its_exit_codes(twin: SimResult, tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]
                                                       ) -> None:
    same = _bag_of(twin, tmp_path / 'same')
    args = ['--twin', '--params-file', str(CONFIG), '--duration', str(SIM_S)]
    assert bag_cli.main(['report', str(same), '--out', str(tmp_path / 'r1')] + args) == 0
    out = capsys.readouterr().out
    assert out.index('metrics:') < out.index('twin: checking against the headless twin')
    assert 'twin: equal to its headless twin (bit-identical): ' \
        f'{len(twin.t)} odometry' in out and '[twin on the compiled engine]' in out
    assert (tmp_path / 'r1' / 'metrics.json').is_file()
    off = _bag_of(twin, tmp_path / 'off', 1e-3)      # beyond the 1e-6 m/s tolerance
    assert bag_cli.main(['report', str(off), '--out', str(tmp_path / 'r2')] + args) == \
        bag_cli.EXIT_DIFFERS
    out = capsys.readouterr().out
    assert 'DIFFERS from its headless twin' in out and '[twin on the reference engine]' in out
    # without --twin: the report alone; --twin without parameter files is bad usage
    assert bag_cli.main(['report', str(off), '--out', str(tmp_path / 'r3')]) == 0
    assert 'twin:' not in capsys.readouterr().out
    assert bag_cli.main(['report', str(off), '--out', str(tmp_path / 'r4'), '--twin']) == \
        bag_cli.EXIT_USAGE
    assert '--twin needs' in capsys.readouterr().err


def test_report_twin_on_an_incomplete_bag_exits_3_without_the_twin(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The audit finds messages missing: exit 3, and the twin is not simulated."""
    from stack_bags import stack_bag
    stack_bag(tmp_path / 'late', duration_s=10.0, record_from_s=3.0)
    rc = bag_cli.main(['report', str(tmp_path / 'late'), '--out', str(tmp_path / 'r'),
                       '--twin', '--params-file', str(CONFIG), '--duration', '10'])
    out = capsys.readouterr().out
    assert rc == bag_cli.EXIT_INCOMPLETE
    assert 'bag INCOMPLETE: ' in out and 'twin:' not in out
