"""The user's cross-track monitor tested with los_mpc_guidance's testing API: against a live
lockstep stack (nominal: no alarm; a cross current: the alarm), replaying a shipped bag, and a
regression of the guidance against a golden run."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import pytest

from lmg_monitor.monitor import CrossTrackMonitor, MonitorParams
from los_mpc_guidance.testing import (assert_bag_complete, assert_close_to, assert_no_violations,
                                      assert_settles, read_run)

DATA = Path(__file__).resolve().parent / 'data'
GOLDEN_RUN = DATA / 'golden_run'


def test_alarm_rule() -> None:
    m = CrossTrackMonitor(MonitorParams(threshold_m=0.1, hold_s=2.0, arm_after_s=10.0))
    assert not m.update(5.0, 3.0)  # not armed yet: still converging
    assert not m.update(11.0, 0.2) and not m.update(12.9, 0.2)
    assert m.update(13.0, 0.2)  # outside for hold_s
    assert not m.update(14.0, 0.05)  # back inside


# (`lockstep`: los_mpc_guidance's own suite runs these lockstep stacks, whose results do not
# depend on the machine's pace, in its CPU-bound half; a package of your own needs neither mark)
@pytest.mark.dds
@pytest.mark.lockstep
def test_no_alarm_on_a_nominal_run_and_the_guidance_equals_the_golden_run(
        lmg_stack: Any, monitor: Any) -> None:
    result = lmg_stack(72.0)  # settled by 60 s, then 12 s armed
    assert_bag_complete(result.run)
    assert_no_violations(result.run)
    assert_settles(result.run, band_m=0.05, by_s=60.0)
    assert monitor.changes == [] and not monitor.monitor.alarm
    assert monitor.monitor.max_abs_y_armed < 0.05  # it did see the run after arming
    # the regression of the guidance against the golden run (70 s, recorded the same way; a
    # lockstep run is deterministic, so its first 70 s are the golden run's, to the tolerance)
    assert_close_to(result.run, read_run(GOLDEN_RUN),
                    {'cross_track': 1e-6, 'delta': 1e-6, 'mu': 1e-6})


@pytest.mark.dds
@pytest.mark.lockstep
def test_alarm_in_a_cross_current(lmg_stack: Any, monitor: Any) -> None:
    # 0.02 m/s across the path: plain LOS keeps a steady cross-track error of about 0.4 m
    result = lmg_stack(67.0, params={'vessel_plant': {'current.y': 0.02}})
    assert_bag_complete(result.run)
    assert monitor.monitor.alarm, monitor.changes
    t_on = monitor.changes[0][0]
    assert 62.0 <= t_on <= 64.0 and monitor.changes[0][1] is True  # armed at 60 s + 2 s hold


@pytest.mark.dds
def test_replayed_bag_drives_the_monitor(lmg_replay: Any, monitor: Any) -> None:
    run = read_run(GOLDEN_RUN)
    # x4 (200 messages/s): the monitor's keep-last 1000 then holds 5 s of its executor falling
    # behind; at x20 a loaded machine lost the sample that was the maximum (0.028671 against
    # the bag's 0.028700 m)
    r = lmg_replay(GOLDEN_RUN, rate=4.0, topics=['/guidance/state'])
    r.wait(120.0)
    end = time.monotonic() + 10.0
    while monitor.monitor.max_abs_y_armed == 0.0 and time.monotonic() < end:
        time.sleep(0.05)  # the last samples in flight (bounded)
    assert not monitor.monitor.alarm
    # the monitor saw exactly what the bag holds after arming
    armed = run.cross_track.value[run.cross_track.t >= monitor.monitor.params.arm_after_s]
    assert monitor.monitor.max_abs_y_armed == pytest.approx(abs(armed).max())
