"""The deadline rule over DDS, tested as a rule, not as a wall-clock measurement.

Solver slowness is injected (``test.solve_delay_s`` wall seconds before every SQP iteration) so
that no solve can finish within the deadline. The rule (README, "Planner and deadline"): at each
tick the planner publishes ``guidance/mu_bounds`` and starts the solve; a one-shot timer
``deadline`` s of *node* time later publishes the solver's incumbent (``best_feasible``) or 0
(``fallback_zero``), with a 'deadline' message and ``iterations`` = -1; a tick whose previous
solve still runs publishes 0 at once ('solver busy'); a tick without fresh inputs publishes 0 at
once. The evidence is what the planner itself stamps and counts, so it does not depend on how
busy the machine is:

- every tick publishes exactly one mu: at every planner status, its ``published./guidance/mu``
  counter equals its ``ticks`` counter; the statuses seen come one tick after the other; the
  ``guidance/mu_stamped`` records arrive in tick order, one per tick stamp;
- each mu lies in the admissible interval of its own tick (``[stamp, mu, low, high]``), and is
  the value the status reports;
- a mu published at the deadline is published after the deadline timer:
  ``publish_delay_node_ms >= deadline_ms`` (node clock, exact), and before the next tick is due
  (``< mpc.sample_time``), the product's own bound (``deadline < mpc.sample_time``: mu is due
  before the next tick);
- ``deadline_misses`` counts every tick the deadline (or a busy solver) decided;
- the vessel still converges (mu admissible at every sample: Theorem 1).

Timing margins (wall clock) only decide *which* branch of the rule a tick takes, and every
branch is checked. At x2 the deadline (0.1 s of node time) is 50 ms of wall time and every
iteration waits 150 ms, so a solve could only beat the deadline if the planner's executor
stalled for ~250 ms; after the cut the solve stops at its next iteration (<= 150 ms), 300 ms of
wall time before the next tick, so 'solver busy' needs a similar stall. At least 80 % of the
ticks must have been decided by the deadline, so the test cannot pass without exercising it.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from dds_helpers import Observer, Processes, Spin, cross_track, start_stack, wait_for

from los_mpc_guidance import contract as c

pytestmark = pytest.mark.dds

RTF = 2.0
DURATION = 70.0  # simulated s: 70 ticks, the rule checked at each; 35 s of wall time
DEADLINE = 0.1  # s of node (simulated) time = 50 ms of wall time at x2
DELAY = 0.15  # wall s before every SQP iteration: three times the wall deadline
SAMPLE_MS = 1000.0  # mpc.sample_time (config/guidance.yaml), ms
#: the share of ticks the deadline must have decided (the rest: a busy solver, no inputs yet, or
#: a solve that beat a stalled deadline timer - each checked against its own branch of the rule)
MIN_DEADLINE_SHARE = 0.8
PUBLISHED_MU = c.published_key('/guidance/mu')


def _num(d: dict[str, str], key: str) -> float:
    return float(d[key])


def _classify(d: dict[str, str]) -> str:
    msg = d['message']
    if 'deadline' in msg:
        return 'deadline'
    if msg == 'solver busy':
        return 'busy'
    if msg.startswith('no fresh') or msg.startswith('Delta ='):
        return 'no_state'
    return 'solved'


def test_slow_solver_every_tick_publishes_one_admissible_mu_at_the_deadline(
        procs: Processes, spin: Spin, tmp_path: Path) -> None:
    obs = spin.add(Observer(spin.ctx))
    start_stack(procs, tmp_path, rtf=RTF, duration=DURATION,
                extra={'mpc_planner': {'test.solve_delay_s': DELAY, 'deadline': DEADLINE}})
    plant = procs.procs['vessel_plant']
    wait_for(lambda: plant.poll() is not None, DURATION / RTF + 120.0, 'the plant to finish')
    assert plant.returncode == 0, procs.log('vessel_plant')
    assert procs.procs['mpc_planner'].poll() is None, procs.log('mpc_planner')

    statuses = obs.diagnostics('/mpc_planner')
    # the tick counter never goes back, idle statuses (no tick due for 1.25 periods of wall
    # time, e.g. at a slow start) included; the rule below is about the ticks' own statuses
    counts = [int(d['ticks']) for d in statuses]
    assert all(b >= a for a, b in zip(counts, counts[1:])), counts
    diag = [d for d in statuses if 'idle' not in d]
    # enough ticks seen for the rule to mean something (the planner's timer skips a period only
    # if its clock jumps by more than T_s; the observer may match the planner a little late)
    assert len(diag) >= 0.8 * DURATION, f'{len(diag)} planner statuses in {DURATION} s'

    # --- every tick publishes exactly one mu, in tick order ---------------------------------
    for d in diag:
        assert int(d[PUBLISHED_MU]) == int(d['ticks']), ('mu published != ticks', d)
    ticks = [int(d['ticks']) for d in diag]
    assert ticks == list(range(ticks[0], ticks[0] + len(ticks))), ticks
    tick_ms = [round(_num(d, 'tick_time') * 1e3) for d in diag]
    assert all(b > a for a, b in zip(tick_ms, tick_ms[1:])), tick_ms
    stamped = obs.rec.mu_stamped
    st_ms = [round(r[0] * 1e3) for r in stamped]
    assert all(b > a for a, b in zip(st_ms, st_ms[1:])), ('mu_stamped out of tick order', st_ms)
    span = (max(st_ms[0], tick_ms[0]), min(st_ms[-1], tick_ms[-1]))
    in_span = lambda xs: [x for x in xs if span[0] <= x <= span[1]]  # noqa: E731
    assert in_span(st_ms) == in_span(tick_ms), 'one mu_stamped per tick stamp'

    # --- each mu admissible at its own tick, and the value the status reports ---------------
    by_stamp = {round(r[0] * 1e3): r for r in stamped}
    for d in diag:
        r = by_stamp.get(round(_num(d, 'tick_time') * 1e3))
        if r is None:
            continue  # before the observer's mu_stamped subscription matched
        _, mu, low, high = r[:4]  # (stamp, mu, low, high, leg)
        assert low - 1e-9 <= mu <= high + 1e-9, (r, d)
        assert mu == pytest.approx(_num(d, 'mu'), rel=1e-5, abs=1e-12), (r, d)

    # --- each tick took one branch of the rule, and kept it ---------------------------------
    deadline_ms = _num(diag[-1], 'deadline_ms')
    assert deadline_ms == pytest.approx(DEADLINE * 1e3)
    kinds = [_classify(d) for d in diag]
    prev_misses = None
    for d, kind in zip(diag, kinds):
        status, mu = d['status'], _num(d, 'mu')
        node_ms = _num(d, 'publish_delay_node_ms')
        misses = int(d['deadline_misses'])
        if kind == 'deadline':
            assert status in ('best_feasible', 'fallback_zero'), d
            assert int(d['iterations']) == -1, d  # published by the deadline, not the solver
            assert status == 'best_feasible' or mu == 0.0, d
            # after the deadline timer (node clock, exact; 1e-3 ms: the diagnostics' 6 digits),
            # and before the next tick is due
            assert deadline_ms - 1e-3 <= node_ms < SAMPLE_MS, d
        elif kind in ('busy', 'no_state'):
            assert status == 'fallback_zero' and mu == 0.0, d
            assert node_ms == 0.0, d  # published within the tick's own callback
        else:  # the solve beat a stalled deadline timer (the rule's other branch)
            assert status in ('optimal', 'best_feasible') and int(d['iterations']) >= 1, d
            # before the deadline, up to one /clock step (20 ms of node time: the solve may end
            # after the clock passed the deadline but before its timer ran)
            assert node_ms <= deadline_ms + 20.0 + 1e-3, d
        if prev_misses is not None and kind in ('deadline', 'busy'):
            assert misses >= prev_misses + 1, ('deadline_misses did not count it', d)
        prev_misses = misses
    counts = {k: kinds.count(k) for k in ('deadline', 'busy', 'no_state', 'solved')}
    delays = [_num(d, 'publish_delay_node_ms') for d, k in zip(diag, kinds) if k == 'deadline']
    walls = [_num(d, 'publish_delay_ms') for d, k in zip(diag, kinds) if k == 'deadline']
    print(f'deadline rule: {len(diag)} ticks seen {counts}; statuses '
          f'{sorted(set(d["status"] for d in diag))}; publish delay at the deadline: node '
          f'{min(delays):.0f}..{max(delays):.0f} ms for a {deadline_ms:.0f} ms deadline, wall '
          f'median {np.median(walls):.1f} max {max(walls):.1f} ms (not asserted)')
    assert counts['deadline'] >= MIN_DEADLINE_SHARE * len(diag), counts
    # the incumbent is used (the warm start's first mu is feasible)
    assert any(d['status'] == 'best_feasible' for d, k in zip(diag, kinds) if k == 'deadline')

    # --- the vessel still converges (every mu admissible: Theorem 1) ------------------------
    t, y = (np.array(a) for a in cross_track(obs.rec))
    print(f'slow solver: |y({t[-1]:.0f})| = {abs(y[-1]):.4f} m')
    # mu = the warm start's first element: Delta stays near 6, which converges, slowly (the
    # headless run with a constant Delta = 6 from y(0) = 4 m: y(35) = 1.6 m, y(70) = 0.28 m)
    assert math.isfinite(y[-1]) and abs(y[-1]) < 0.4 and np.all(np.abs(y[t > 35.0]) < 2.0)
    late = np.abs(y[t > t[-1] - 10.0])
    assert late.max() < np.abs(y[(t > 25.0) & (t < 35.0)]).min(), 'still closing in'
