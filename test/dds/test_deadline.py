"""The deadline rule over DDS: with solver slowness injected (test.solve_delay_s) so that no
solve finishes in time, mu is still published every period, late by no more than a small
bound, it is the best feasible iterate or zero (inside the admissible interval of its tick), the
diagnostics say so, and the vessel still converges."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from dds_helpers import Observer, Processes, Spin, cross_track, start_stack, wait_for

pytestmark = pytest.mark.dds

RTF = 5.0
DURATION = 100.0
DEADLINE = 0.25  # s (simulated) = 50 ms of wall time at x5
DELAY = 0.1  # wall s before every SQP iteration: > the wall deadline, no iteration fits
# the planner's own publish delay (tick to publish, wall clock) may exceed the wall deadline by
# this (measured on an idle 2-core machine: median 1 ms, max 8-15 ms; the bound also holds with
# other suites running)
LATE_WALL_MS = 50.0
OBSERVER_SLACK = 0.6  # s (simulated; 120 ms of wall time at x5)


def test_slow_solver_still_publishes_on_time_and_converges(procs: Processes, spin: Spin,
                                                          tmp_path: Path) -> None:
    obs = spin.add(Observer(spin.ctx))
    start_stack(procs, tmp_path, rtf=RTF, duration=DURATION,
                extra={'mpc_planner': {'test.solve_delay_s': DELAY, 'deadline': DEADLINE}})
    plant = procs.procs['vessel_plant']
    wait_for(lambda: plant.poll() is not None, DURATION / RTF + 60.0, 'the plant to finish')
    assert plant.returncode == 0, procs.log('vessel_plant')
    assert procs.procs['mpc_planner'].poll() is None, procs.log('mpc_planner')

    mu = obs.rec.mu
    times = np.array([t for t, _ in mu])
    # every tick published one (the planner's count), and this observer received one per
    # period from its first (its subscription may match the planner a little late)
    ticks = int(obs.diagnostics('/mpc_planner')[-1]['ticks'])
    assert ticks >= DURATION - 2, f'{ticks} planner ticks in {DURATION} s'
    assert times[0] < 30.0 and len(mu) >= times[-1] - times[0] - 1, (len(mu), times[0])
    # every period (ticks at whole simulated seconds). Seen from this process the receipt time
    # also carries the observer's own executor lag (it takes ~750 messages/s at x5), so the
    # bound here is loose; the tight one is the planner's own measurement below.
    gaps = np.diff(times[times > 0.5])
    assert gaps.max() <= 1.0 + DEADLINE + OBSERVER_SLACK, gaps.max()
    late = times[times > 0.5] - np.floor(times[times > 0.5])
    assert late.max() <= DEADLINE + OBSERVER_SLACK, late.max()
    # each mu lies in the admissible interval published at its tick (best feasible or 0)
    bounds = obs.rec.bounds
    for t, m in mu:
        before = [b for tb, b in bounds if tb <= t]
        assert before, 'no mu_bounds before a mu'
        low, high = before[-1][0], before[-1][1]
        assert low - 1e-9 <= m <= high + 1e-9, (t, m, low, high)
    # the diagnostics say what happened
    diag = [d for d in obs.diagnostics('/mpc_planner') if float(d['tick_time']) > 0.0]
    assert len(diag) >= 0.5 * (DURATION - 2)
    assert {d['status'] for d in diag} <= {'best_feasible', 'fallback_zero'}
    assert any(d['status'] == 'best_feasible' for d in diag)  # the warm start's first mu
    assert all('deadline' in d['message'] or d['status'] == 'fallback_zero' for d in diag)
    last = diag[-1]
    assert int(last['deadline_misses']) >= int(last['ticks']) - 3
    for d in diag:
        assert float(d['publish_delay_ms']) <= float(d['deadline_ms']) + LATE_WALL_MS, d
    # the vessel still converges
    t, y = (np.array(a) for a in cross_track(obs.rec))
    print(f'slow solver: |y({t[-1]:.0f})| = {abs(y[-1]):.4f} m, max publish delay '
          f'{max(float(d["publish_delay_ms"]) for d in diag):.1f} ms (wall) for a '
          f'{float(last["deadline_ms"]):.1f} ms deadline; statuses '
          f'{sorted({d["status"] for d in diag})}')
    excess = [float(d['publish_delay_ms']) - float(d['deadline_ms']) for d in diag]
    print(f'publish delay - deadline (wall ms): median {np.median(excess):.1f}, max '
          f'{max(excess):.1f}')
    # mu = the warm start's first element: Delta stays near 6, which converges (slowly)
    assert math.isfinite(y[-1]) and abs(y[-1]) < 0.1 and np.all(np.abs(y[t > 50.0]) < 1.0)
