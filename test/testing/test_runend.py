"""The run-end lines (los_mpc_guidance.runend, ROS-free): the cut line's form, the simulated span
read back from the plant's last end line, the recorder's disk-full line; and `los_mpc_bag
report` on a disk that is full: one line and exit 6, never a traceback."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
from pathlib import Path

import pytest

from los_mpc_guidance import runend
from los_mpc_guidance.nodes.mcap_recorder import unwritable_line
from los_mpc_guidance.tools import bag_cli

REPO = Path(__file__).resolve().parents[2]
GOLDEN_BAG = REPO / 'test' / 'data' / 'golden_bag'


def test_cut_line_names_the_time_the_span_and_the_reason() -> None:
    assert runend.cut_line(58.0, 70.0, 'autopilot answered no step for 10.0 s') == \
        'run cut at t = 58.0 of 70.0 s: autopilot answered no step for 10.0 s'
    assert runend.cut_line(69.98, 70.0, 'x') == 'run cut at t = 69.98 of 70.0 s: x'
    assert runend.cut_line(None, 100.0, 'x') == 'run cut at t = ? of 100.0 s: x'
    assert runend.cut_line(3.5, 0.0, 'x') == 'run cut at t = 3.5 s: x'  # a run until stopped
    assert runend.span_line(12.0, 100.0) == 'simulated 12.0 of 100.0 s'


PLANT_LOG = """[INFO] [1.0] [vessel_plant]: plant: dt=0.005 s (euler), odom 50.0 Hz, lockstep
[INFO] [2.0] [vessel_plant]: 3 odom subscribers (...): simulated time starts
{end}
"""


@pytest.mark.parametrize('end, span', [
    ('[INFO] [9.0] [vessel_plant]: simulated 70.000 s (duration = 70.0 s): stopping', 70.0),
    ('[ERROR] [9.0] [vessel_plant]: run cut at t = 58.0 of 70.0 s: autopilot answered no step '
     'for 10.0 s (lockstep.timeout; no cmd/stamped for t = 58.00 s)', 58.0),
    ('[vessel_plant] run end: stopped by a signal at t = 31.24 of 70.0 s', 31.24),
    ('', None),  # killed outright: no end line
])
def test_the_span_is_read_from_the_plants_end_line(end: str, span: float | None,
                                                   tmp_path: Path) -> None:
    log = PLANT_LOG.format(end=end)
    assert runend.plant_span(log) == span
    assert runend.reached(runend.plant_span(log), 70.0) is (span == 70.0)
    assert (runend.plant_cut(log) is not None) is ('run cut' in end)
    f = tmp_path / 'vessel_plant.log'
    f.write_text(log)
    # the command line run_stack.sh uses: the span, or exit 1 and nothing
    r = subprocess.run([sys.executable, '-m', 'los_mpc_guidance.runend',
                        'span', str(f)], capture_output=True, text=True, timeout=60)
    assert (r.returncode, r.stdout.strip()) == ((0, runend.fmt_s(span)) if span is not None
                                                else (1, ''))


def test_the_last_end_line_wins() -> None:
    """A plant that left lockstep and was then stopped: the later line is where it was."""
    log = ('lockstep left at t = 5.0 of 70.0 s: autopilot answered no step for 10.0 s; running '
           'on freely\n[vessel_plant] run end: stopped by a signal at t = 41.5 of 70.0 s\n')
    assert runend.plant_span(log) == 41.5
    assert runend.left_lockstep(log) == ('lockstep left at t = 5.0 of 70.0 s: autopilot '
                                         'answered no step for 10.0 s; running on freely')


def test_the_recorders_end_line_says_disk_full_or_unwritable() -> None:
    full = OSError(errno.ENOSPC, 'No space left on device')
    assert unwritable_line(12.34, full, 'cannot write /odom to /b') == \
        'disk full at t = 12.34 s: cannot write /odom to /b: [Errno 28] No space left on device'
    denied = OSError(errno.EACCES, 'Permission denied')
    assert unwritable_line(None, denied, 'cannot create the bag').startswith(
        'bag unwritable at t = ? s: cannot create the bag: [Errno 13]')


def _full_tmpfs(where: Path) -> bool:
    """A 256-KB tmpfs filled up (root only; False when it cannot be mounted)."""
    where.mkdir()
    if os.geteuid() != 0 or subprocess.run(
            ['mount', '-t', 'tmpfs', '-o', 'size=256k', 'tmpfs', str(where)],
            capture_output=True).returncode != 0:
        return False
    try:
        with open(where / 'filler', 'wb') as f:
            while True:
                f.write(b'\0' * 4096)
                f.flush()
    except OSError as err:
        assert err.errno == errno.ENOSPC
    return True


def test_report_on_a_full_disk_says_so_in_one_line(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str],
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """The report's output folder on a full disk (a filled tmpfs; without root, savefig made to
    fail with ENOSPC, the same error): exit 6 and one `los_mpc_bag: error: report: ...` line
    naming the error, no traceback."""
    full = tmp_path / 'full'
    mounted = _full_tmpfs(full)
    if not mounted:
        import matplotlib.figure

        def no_space(*_a: object, **_k: object) -> None:
            raise OSError(errno.ENOSPC, 'No space left on device')
        monkeypatch.setattr(matplotlib.figure.Figure, 'savefig', no_space)
    try:
        rc = bag_cli.main(['report', str(GOLDEN_BAG), '--out', str(full / 'report')])
    finally:
        if mounted:
            subprocess.run(['umount', '-l', str(full)], capture_output=True)
    out, err = capsys.readouterr()
    assert rc == bag_cli.EXIT_IO == 6
    lines = err.strip().splitlines()
    assert lines[-1].startswith('los_mpc_bag: error: report: [Errno 28] No space left on device'), err
    assert 'Traceback' not in out + err
