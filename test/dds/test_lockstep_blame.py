"""Whom the lockstep watchdog names when the planner does not answer: at a planner instant the
autopilot's commands wait for the planner's mu, so with neither in, the plant's waiting line and
its cut line name the planner too (the planner is the node that did not answer; before, only the
autopilot was named)."""

from __future__ import annotations

import os
import re
import signal
from pathlib import Path

import pytest
from dds_helpers import Processes, Spin, stack_argv, wait_for
from test_lockstep import RawObserver, _lockstep_overlay

from los_mpc_guidance import contract as c

pytestmark = [pytest.mark.dds, pytest.mark.lockstep]


def test_a_stopped_planner_is_named_by_the_watchdog(procs: Processes, spin: Spin,
                                                    tmp_path: Path) -> None:
    obs = spin.add(RawObserver(spin.ctx))
    overlay = _lockstep_overlay(tmp_path, 1000.0, timeout=3.0)
    for n in ('vessel_plant', 'autopilot', 'mpc_planner'):
        procs.start(n, stack_argv(overlay))
    wait_for(lambda: len(obs.raw[c.ODOM]) > 100, 60.0,
             lambda: 'the lockstep run going; ' + obs.barrier(procs))
    planner = procs.procs['mpc_planner']
    os.killpg(planner.pid, signal.SIGSTOP)  # (procs.close() kills the group at teardown)
    plant = procs.procs['vessel_plant']
    wait_for(lambda: plant.poll() is not None, 60.0, 'the plant to stop the run')
    log = procs.log('vessel_plant')
    assert plant.returncode == 1, log
    # the step it stopped at is a planner instant (a whole second: mu_period = 1 s)
    m = re.search(r'run cut at t = ([0-9.]+) of 1000\.0 s: autopilot answered no step for '
                  r'3\.0 s \(lockstep\.timeout; no cmd/stamped for t = ([0-9.]+) s; at this '
                  r"planner instant it waits for mpc_planner's guidance/mu_stamped, which has "
                  r'not come either\)', log)
    assert m, log
    assert float(m[2]) == round(float(m[2])), m[0]
    assert re.search(r'lockstep: waiting [0-9.]+ s for autopilot \(cmd/stamped for t = '
                     r"[0-9.]+ s; at this planner instant it waits for mpc_planner's", log), log
