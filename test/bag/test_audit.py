"""The bag audit (no DDS): publish counters in /diagnostics against the bag, on complete
bags, a bag with a chunk removed, a bag that starts late and a bag without counters; the
``los_mpc_bag report`` line, late-start marking and exit code."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from mcap.reader import make_reader
from stack_bags import stack_bag

from los_mpc_guidance.bag.audit import audit_bag
from los_mpc_guidance.bag.reader import open_bag
from los_mpc_guidance.bag.recover import recover
from los_mpc_guidance.tools import bag_cli


def test_complete_bag_is_complete(tmp_path: Path) -> None:
    stack_bag(tmp_path / 'b', duration_s=10.0)
    a = audit_bag(open_bag(tmp_path / 'b', strict=True))
    assert a.complete and a.line() == 'bag complete'
    assert a.late_start_s is None
    # the plant's last status (9.5 s) counts 475 odometry messages, all in the bag
    assert a.topics['/odom'].expected == a.topics['/odom'].recorded == 475
    assert a.topics['/diagnostics'].expected == 3 * 9        # arrays before each last one
    assert a.topics['/guidance/mu'].expected == 10


def test_dropped_interval_is_reported_with_its_gap(tmp_path: Path) -> None:
    stack_bag(tmp_path / 'b', duration_s=10.0, drop=(4.0, 6.0))
    a = audit_bag(open_bag(tmp_path / 'b', strict=True))
    assert a.incomplete
    cmd = a.topics['/cmd/surge']
    assert cmd.missing == 100 and cmd.missing_at_start == 0
    assert len(cmd.gaps) == 1
    g0, g1 = cmd.gaps[0]                   # last message before the gap .. first after it
    assert g0 == pytest.approx(3.98) and g1 == pytest.approx(6.0)
    assert a.topics['/guidance/mu'].missing == 2
    assert '/cmd/surge 100 of 475 missing (gaps: 3.98-6.00 s)' in a.line()
    assert a.line().startswith('bag INCOMPLETE: ')


def test_chunk_removed_is_reported(tmp_path: Path) -> None:
    """A real chunk destroyed in the file (read past, then dropped by recover)."""
    bag = tmp_path / 'c'
    stack_bag(bag, duration_s=10.0, chunk_size=2048)
    n_before = open_bag(bag, strict=True).message_count
    mcap = bag / 'c_0.mcap'
    with open(mcap, 'rb') as f:
        idx = make_reader(f).get_summary().chunk_indexes
    victim = idx[len(idx) // 2]
    data = bytearray(mcap.read_bytes())
    mid = victim.chunk_start_offset + victim.chunk_length // 2
    data[mid:mid + 8] = b'\xff' * 8
    mcap.write_bytes(bytes(data))
    recover(bag, backup=False)
    b = open_bag(bag, strict=True)
    a = audit_bag(b)
    assert a.incomplete and a.late_start_s is None
    # every message of the chunk (from the middle of the run) is counted as missing
    assert sum(ta.missing for ta in a.topics.values()) == n_before - b.message_count > 0
    t0, t1 = victim.message_start_time * 1e-9, victim.message_end_time * 1e-9
    for topic in ('/odom', '/cmd/surge'):
        ta = a.topics[topic]
        assert ta.missing > 0 and ta.gaps, topic
        # the gap spans the destroyed chunk's log times (one period either side at most)
        assert any(g0 <= t0 + 1e-9 and g1 >= t1 - 1e-9 and g1 - g0 <= t1 - t0 + 0.05
                   for g0, g1 in ta.gaps), (topic, ta.gaps, t0, t1)
        assert f'{topic} {ta.missing} of {ta.expected} missing (gaps: ' in a.line()


def test_late_start_is_reported_with_the_missing_start(tmp_path: Path) -> None:
    stack_bag(tmp_path / 'late', duration_s=10.0, record_from_s=3.0)
    a = audit_bag(open_bag(tmp_path / 'late', strict=True))
    assert a.incomplete
    cmd = a.topics['/cmd/surge']
    assert cmd.missing == cmd.missing_at_start == 150
    assert cmd.gaps == [pytest.approx((0.0, 3.0))]
    assert a.late_start_s == pytest.approx(3.0)
    assert '/cmd/surge 150 of 475 missing (gaps: 0.00-3.00 s)' in a.line()


def test_report_prints_the_line_marks_a_late_start_and_exits_3(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    stack_bag(tmp_path / 'late', duration_s=10.0, record_from_s=3.0)
    rc = bag_cli.main(['report', str(tmp_path / 'late'), '--out', str(tmp_path / 'r')])
    out, err = capsys.readouterr()
    assert rc == bag_cli.EXIT_INCOMPLETE == 3
    assert 'bag INCOMPLETE: ' in out and '/cmd/surge 150 of 475 missing' in out
    lines = out.splitlines()
    late = [i for i, ln in enumerate(lines) if 'computed from a late start at t = 3.00 s' in ln]
    conv = [i for i, ln in enumerate(lines) if 'convergence:' in ln]
    assert late and conv and late[0] < conv[0]          # said before any figure
    assert err.strip().startswith('los_mpc_bag: bag INCOMPLETE')


def test_report_on_complete_bag_says_complete(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    stack_bag(tmp_path / 'ok', duration_s=5.0)
    rc = bag_cli.main(['report', str(tmp_path / 'ok'), '--out', str(tmp_path / 'r')])
    out, _ = capsys.readouterr()
    assert rc == 0
    assert re.search(r'^  bag complete$', out, re.MULTILINE)
    assert 'late start' not in out


def test_bag_without_counters_keeps_working(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    stack_bag(tmp_path / 'old', duration_s=5.0, counters=False)
    a = audit_bag(open_bag(tmp_path / 'old'))
    assert not a.has_counters and a.line() == 'audit: no publish counters in the bag'
    rc = bag_cli.main(['report', str(tmp_path / 'old'), '--out', str(tmp_path / 'r')])
    out, _ = capsys.readouterr()
    assert rc == 0 and 'audit: no publish counters in the bag' in out


def test_recorder_late_start_note_alone_marks_the_report(tmp_path: Path) -> None:
    """A recorder that saw the run start late says so in custom_data; the audit keeps it."""
    import yaml
    stack_bag(tmp_path / 'n', duration_s=5.0, counters=False)
    meta_path = tmp_path / 'n' / 'metadata.yaml'
    doc = yaml.safe_load(meta_path.read_text())
    doc['rosbag2_bagfile_information']['custom_data'] = {'late_start_s': '2.5',
                                                         'lost./cmd/surge': '4'}
    meta_path.write_text(yaml.safe_dump(doc))
    a = audit_bag(open_bag(tmp_path / 'n'))
    assert a.late_start_s == 2.5 and a.lost == {'/cmd/surge': 4}


def test_info_shows_the_recorders_notes(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                        ) -> None:
    import yaml
    stack_bag(tmp_path / 'n', duration_s=2.0)
    meta_path = tmp_path / 'n' / 'metadata.yaml'
    doc = yaml.safe_load(meta_path.read_text())
    doc['rosbag2_bagfile_information']['custom_data'] = {
        'late_start': 'the first /odom is stamped 2.500 s into simulated time',
        'late_start_s': '2.500', 'lost./cmd/surge': '4'}
    meta_path.write_text(yaml.safe_dump(doc))
    assert bag_cli.main(['info', str(tmp_path / 'n')]) == 0
    out = capsys.readouterr().out
    assert 'Late start:        the first /odom is stamped 2.500 s' in out and '(t = 2.500 s)' in out
    assert 'Lost (recorder):   /cmd/surge 4' in out


def test_only_recorded_topics_are_audited(tmp_path: Path) -> None:
    """/stack/ready is counted by every node but not recorded: not missing. A topic the
    recorder says it records but that never reached the bag is missing entirely."""
    stack_bag(tmp_path / 'a', duration_s=3.0)
    assert audit_bag(open_bag(tmp_path / 'a')).line() == 'bag complete'
    stack_bag(tmp_path / 'b', duration_s=3.0,
              recorded_topics='/cmd/surge,/diagnostics,/guidance/cross_track_error,'
                              '/guidance/mu,/odom,/stack/ready')
    a = audit_bag(open_bag(tmp_path / 'b'))
    assert a.topics['/stack/ready'].missing == a.topics['/stack/ready'].expected == 3
    assert '/stack/ready 3 of 3 missing' in a.line()


def test_hold_at_t0_before_the_recorder_matched_is_not_a_loss(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The plant repeats its t = 0 odometry while it waits; the recorder matched it after 3
    of them: the bag is complete (no simulated time missing), and the report says what was
    published before the start."""
    stack_bag(tmp_path / 'h', duration_s=3.0, hold_ticks=10, hold_recorded_from=3)
    a = audit_bag(open_bag(tmp_path / 'h'))
    assert a.line() == 'bag complete' and a.late_start_s is None
    assert a.topics['/odom'].held_at_start == 3 and a.topics['/odom'].missing == 0
    assert bag_cli.main(['report', str(tmp_path / 'h'), '--out', str(tmp_path / 'r')]) == 0
    out = capsys.readouterr().out
    assert 'before the start (t = 0, while the stack waited for the recorder): /odom 3' in out
    # the same loss after the start of simulated time is a loss
    stack_bag(tmp_path / 'g', duration_s=3.0, drop=(0.0, 0.06))
    g = audit_bag(open_bag(tmp_path / 'g'))
    assert g.incomplete and g.topics['/odom'].missing == 3 and g.topics['/odom'].gaps
