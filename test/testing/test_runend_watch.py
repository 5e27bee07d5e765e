"""The rules of a lockstep run's end that need no ROS (los_mpc_guidance.runend): the watch on
the plant (a plant heard neither by a step nor by a status for lockstep.timeout s cuts the run;
a slow plant never does), the start barrier's verdict (a recorded run is refused, not started
without its recorder), and the refusal and cut lines read back from a log."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from los_mpc_guidance import runend
from los_mpc_guidance.runend import PlantWatch, barrier_verdict


def test_a_silent_plant_is_cut_after_the_timeout_naming_it_and_the_last_step() -> None:
    w = PlantWatch(10.0)
    w.step(3.38, 100.0)
    w.step(3.4, 100.5)
    assert w.overdue(110.5) is None  # exactly the timeout: not yet
    why = w.overdue(110.6)
    assert why == ('vessel_plant published no step for 10.0 s (lockstep.timeout; no status '
                   'either: stopped or hung)')
    assert w.cut(100.0) == f'run cut at t = 3.4 of 100.0 s: {why}'
    assert w.cut() == f'run cut at t = 3.4 s: {why}'


def test_a_slow_plant_is_never_cut_its_statuses_keep_it_alive() -> None:
    """A plant that steps once every 9 s (a loaded machine; timeout 10 s), or that holds a
    step for 60 s waiting for another node while its status keeps coming every 1.5 s, is
    never cut: only no sign at all for the timeout counts."""
    w = PlantWatch(10.0)
    t = 0.0
    for k in range(50):
        w.step(0.02 * k, t)
        assert w.overdue(t + 9.0) is None
        t += 9.0
    w.step(1.0, t)
    for i in range(1, 41):  # 60 s of statuses only
        assert w.overdue(t + 1.5 * i) is None
        w.status(t + 1.5 * i, 'lockstep: waiting for mpc_planner (...)')
    assert w.overdue(t + 60.0 + 9.9) is None
    assert w.overdue(t + 60.0 + 10.1) is not None


def _checks(w: PlantWatch, start: float, end: float, period: float = 0.25) -> str | None:
    """``w.check`` every ``period`` wall s from ``start`` to ``end``: the first reason, if any."""
    t = start
    while t <= end + 1e-9:
        why = w.check(t)
        if why is not None:
            return why
        t += period
    return None


def test_the_periodic_check_cuts_a_plant_silent_for_the_timeout_and_not_before() -> None:
    w = PlantWatch(3.0)
    w.step(0.0, 0.0)
    for k in range(1, 40):  # a slow plant: one step every wall second
        assert _checks(w, k - 1.0, k - 0.01) is None
        w.step(0.02 * k, float(k))
    assert _checks(w, 39.0, 41.9) is None
    assert _checks(w, 42.0, 42.5) is not None  # 3 s after its last step


def test_a_watcher_that_was_itself_stopped_does_not_cut_at_once() -> None:
    """The watcher stopped for 20 s (SIGSTOP on the autopilot; what the plant sent meanwhile
    waits in its queues): its first check after that counts the silence afresh; a plant that
    is still silent is cut a timeout later."""
    w = PlantWatch(3.0)
    w.step(1.0, 0.0)
    assert _checks(w, 0.0, 1.0) is None
    assert w.check(21.0) is None  # not a cut: the watcher did not look for 20 s
    w.status(21.1)  # its queued messages, taken now
    assert _checks(w, 21.25, 24.0) is None
    assert _checks(w, 24.25, 24.5) is not None


def test_nothing_is_cut_before_the_plant_was_heard_nor_after_it_finished() -> None:
    w = PlantWatch(2.0)
    assert w.overdue(1e6) is None  # not started yet (a slow start-up is not a stopped plant)
    w.status(0.0, 'lockstep: waiting for the start barrier (simulated time held at 0)')
    assert w.overdue(2.5) is not None  # stopped in the start barrier: cut, no step seen
    assert 'not even its first one' in w.reason() and w.cut(30.0).startswith('run cut at t = ? of 30.0 s')
    w.step(0.0, 3.0)
    w.status(4.0, f'{runend.PLANT_DONE_STATUS}: simulated 30.0 s')
    assert w.done and w.overdue(1e6) is None


def test_the_watch_names_the_trusted_plant_and_refuses_a_bad_timeout() -> None:
    w = PlantWatch(0.5, plant='plant2')
    w.step(1.0, 0.0)
    assert (w.overdue(0.6) or '').startswith('plant2 published no step for 0.5 s')
    for bad in (0.0, -1.0, float('nan'), float('inf')):
        with pytest.raises(ValueError, match='timeout'):
            PlantWatch(bad)


@pytest.mark.parametrize('missing, waited, stalled, recorder, verdict', [
    ([], 0.0, 0.0, 'mcap_recorder', 'start'),
    ([], 99.0, 99.0, 'mcap_recorder', 'start'),
    (['mcap_recorder'], 29.0, 29.0, 'mcap_recorder', 'wait'),
    (['mcap_recorder'], 31.0, 31.0, 'mcap_recorder', 'refuse'),
    (['mcap_recorder (matched autopilot)'], 31.0, 31.0, 'mcap_recorder', 'refuse'),
    # a slow start that progresses (the recorder matched a node 5 s ago) is not refused
    (['mcap_recorder (matched autopilot)'], 300.0, 5.0, 'mcap_recorder', 'wait'),
    (['autopilot'], 31.0, 31.0, 'mcap_recorder', 'start anyway'),  # the watchdog names it
    (['autopilot'], 31.0, 1.0, 'mcap_recorder', 'start anyway'),
    (['autopilot', 'mcap_recorder'], 31.0, 31.0, 'mcap_recorder', 'refuse'),
    (['mcap_recorder'], 31.0, 31.0, None, 'start anyway'),  # not recorded: not awaited
    (['mcap_recorder_2'], 31.0, 31.0, 'mcap_recorder', 'start anyway'),
])
def test_the_barrier_refuses_a_recorded_run_without_its_recorder(
        missing: list[str], waited: float, stalled: float, recorder: str | None,
        verdict: str) -> None:
    assert barrier_verdict(missing, waited, 30.0, recorder, stalled=stalled) == verdict
    if stalled == waited:
        assert barrier_verdict(missing, waited, 30.0, recorder) == verdict


REFUSED_LOG = """[INFO] [1.0] [vessel_plant]: plant: dt=0.005 s (euler), odom 50.0 Hz, lockstep
[INFO] [6.0] [vessel_plant]: start barrier: 5 s; ...; not ready: ['mcap_recorder']
[ERROR] [31.0] [vessel_plant]: run refused: mcap_recorder not ready, and the start barrier made no progress for wait_timeout = 30.0 s (...)
"""
AUTOPILOT_LOG = """[INFO] [1.0] [autopilot]: ...
[ERROR] [20.0] [autopilot]: run cut at t = 3.4 s: vessel_plant published no step for 10.0 s (x)
"""


def test_refusal_and_a_nodes_cut_read_back_from_the_logs(tmp_path: Path) -> None:
    assert runend.refused_line('why') == 'run refused: why'
    assert runend.plant_refused(REFUSED_LOG) == (
        'run refused: mcap_recorder not ready, and the start barrier made no progress for '
        'wait_timeout = 30.0 s (...)')
    assert runend.plant_span(REFUSED_LOG) == 0.0  # nothing was simulated
    assert runend.plant_refused(AUTOPILOT_LOG) is None
    assert runend.plant_span(AUTOPILOT_LOG) == 3.4
    assert runend.cut_reason('run cut at t = 3.4 s: vessel_plant x (y: z)') == 'vessel_plant x (y: z)'
    assert runend.cut_reason('run cut at t = ? of 30.0 s: a: b') == 'a: b'
    (tmp_path / 'p.log').write_text(REFUSED_LOG)
    (tmp_path / 'a.log').write_text(AUTOPILOT_LOG)

    def cli(*args: str) -> tuple[int, str]:
        r = subprocess.run([sys.executable, '-m', 'los_mpc_guidance.runend', *args],
                           capture_output=True, text=True)
        return r.returncode, r.stdout.strip()
    assert cli('refused', str(tmp_path / 'p.log'))[1].startswith('run refused: mcap_recorder')
    assert cli('reason', str(tmp_path / 'a.log')) == (
        0, 'vessel_plant published no step for 10.0 s (x)')
    assert cli('span', str(tmp_path / 'a.log')) == (0, '3.4')
    assert cli('reason', str(tmp_path / 'p.log'))[0] == 1
    assert cli('refused', str(tmp_path / 'a.log'))[0] == 1
