"""The full stack over real DDS, separate processes, faster than real time with /clock: from the
paper's start (y0 = 4 m) it converges, and its y(t) matches the core's headless simulation."""

from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np
import pytest
from dds_helpers import (CONFIG, Observer, Processes, Spin, cross_track, start_stack,
                         wait_for)

from los_mpc_guidance import contract as c
from los_mpc_guidance.core.simulation import SimConfig, simulate
from los_mpc_guidance.tools.twin import twin_config

#: the stack's configuration (config/guidance.yaml) as the headless twin reads it
_CFG = twin_config([CONFIG], 100.0)
DELTA1, DELTA2 = _CFG.stability.delta1, _CFG.stability.delta2  # m, Theorem 1's bounds
MU_TIMEOUT = _CFG.mu_timeout  # s, the autopilot's

# realtime: the stack free-running at x5 and x1 against the simulation (conftest: run last,
# not beside the CPU-bound half)
pytestmark = [pytest.mark.dds, pytest.mark.realtime]


def run_and_compare(procs: Processes, spin: Spin, tmp_path: Path, rtf: float,
                    duration: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, Observer]:
    obs = spin.add(Observer(spin.ctx))
    # a generous deadline (0.9 s simulated = 180 ms of wall time at x5) so that the numbers, not
    # the machine's load, decide mu: the deadline rule has its own test (test_deadline.py)
    start_stack(procs, tmp_path, rtf=rtf, duration=duration,
                extra={'mpc_planner': {'deadline': 0.9}})
    t0 = time.monotonic()
    plant = procs.procs['vessel_plant']
    wait_for(lambda: plant.poll() is not None, duration / rtf + 60.0, 'the plant to finish')
    wall = time.monotonic() - t0
    assert plant.returncode == 0, procs.log('vessel_plant')
    for name in ('autopilot', 'mpc_planner'):
        assert procs.procs[name].poll() is None, procs.log(name)
    t, y = (np.array(a) for a in cross_track(obs.rec))
    # the run seen (but for a tail the plant may not wait for), densely enough to compare: this
    # process may lag behind a plant at x5 on a loaded machine and its reader (keep-last 1000)
    # lose samples the writer could not hold;
    # the plant publishes every period (its own counter, below), the question is the stack
    tail = min(10.0, 0.2 * duration)
    assert t[0] == 0.0 and y[0] == pytest.approx(4.0) and t[-1] >= duration - tail, (t[0], t[-1])
    assert len(t) > 0.5 * duration * 50, f'{len(t)} odometry messages for {duration} s at 50 Hz'
    assert np.max(np.diff(t)) < 5.0, 'a gap of more than 5 s in the odometry received'
    ref = simulate(SimConfig(duration=duration))
    err = np.abs(y - np.interp(t, ref.t, ref.cross_track))
    print(f'rtf {rtf}: {duration} s simulated in {wall:.1f} s wall; max |y_dds - y_sim| = '
          f'{err.max():.4f} m at t = {t[err.argmax()]:.2f} s, rms {np.sqrt(np.mean(err**2)):.4f} m')
    return t, y, err, obs


def test_stack_100s_at_rtf_5_converges_and_matches_simulation(
        procs: Processes, spin: Spin, tmp_path: Path) -> None:
    # x5, not x10: free-running, the planner's timer skips a period whenever its clock jumps by
    # more than T_s, i.e. when its executor stalls for T_s / RTF of wall time; beside two busy
    # loops 100-ms stalls were seen (95 of 101 ticks at x10), 200 ms (x5) were not
    t, y, err, obs = run_and_compare(procs, spin, tmp_path, rtf=5.0, duration=100.0)
    # converged, by Theorem 1's rule rather than by how fast this machine let the MPC decide:
    # every mu admissible at its own tick (the planner's stamped records) and every step's
    # Delta in [Delta1, Delta2] (the autopilot's counters, below) make y converge, whichever
    # admissible mu a tick's deadline left (the incumbent or 0: Delta held); the bound is the
    # slowest of the constant-Delta runs in [Delta1, Delta2], Delta2's (headless: |y(100)| =
    # 0.48 m from 4 m; the MPC's 0.016 m, Delta held at 6 m 0.038 m)
    slowest = simulate(SimConfig(duration=100.0, delta_mode='constant', delta0=DELTA2))
    assert np.all(np.isfinite(y)) and abs(y[-1]) <= abs(slowest.cross_track[-1]) + 0.05, y[-1]
    assert np.abs(y[t > 80.0]).max() < np.abs(y[(t > 20.0) & (t < 40.0)]).min(), \
        'still closing in'
    for stamp, mu, low, high, *_ in obs.rec.mu_stamped:
        assert low - 1e-9 <= mu <= high + 1e-9, ('mu outside its own tick\'s interval', stamp)
    assert len(obs.rec.mu_stamped) > 0
    statuses = obs.diagnostics('/mpc_planner')  # the observer may miss some
    diag = statuses[-1]
    ticks_seen = [d for d in statuses if 'idle' not in d]
    # every tick published one mu (the planner's own counters, whatever the load) ...
    assert int(diag[c.published_key('/guidance/mu')]) == int(diag['ticks']), diag
    # ... in counter order at non-decreasing stamps of node time. How many ticks a run gets is
    # the machine's (the timer skips a period when the planner's clock jumps past it, an
    # executor stall of more than T_s / RTF, and catches up one after a late /clock: two
    # ticks at t = 1.54 s seen), so no count is asserted; what a period without a tick does
    # is the rule's: mu ages, and the autopilot replaces a mu older than mu_timeout by 0 and
    # counts it (below)
    by_tick = {int(d['ticks']): float(d['tick_time']) for d in ticks_seen}
    ks = sorted(by_tick)
    assert len(ks) >= 2 and ks[-1] <= int(diag['ticks']), (ks[:5], ks[-5:])
    assert all(by_tick[b] >= by_tick[a] for a, b in zip(ks, ks[1:])), by_tick
    gaps = [(by_tick[b] - by_tick[a], b - a) for a, b in zip(ks, ks[1:])]
    longest = max(g for g, n in gaps if n == 1) if any(n == 1 for _, n in gaps) else 0.0
    # misses are the machine's (0 on an idle machine; beside busy loops a third of the ticks
    # was seen): not bounded, but each one handled by the deadline rule (test_deadline.py),
    # from what the planner stamps and counts: counted, the best feasible iterate or 0,
    # published after the deadline timer (node time)
    deadline_ms = float(ticks_seen[-1]['deadline_ms'])
    # (each status carries the counter as it was when published, and a busy tick's status may
    # go out before the previous tick's: a miss status's counter covers every miss status
    # seen up to it, in whatever order)
    seen_misses = 0
    for d in ticks_seen:
        msg, status, mu = d['message'], d['status'], float(d['mu'])
        node_ms = float(d['publish_delay_node_ms'])
        if 'deadline' in msg:
            assert status in ('best_feasible', 'fallback_zero') and int(d['iterations']) == -1, d
            assert status == 'best_feasible' or mu == 0.0, d
            # after the deadline timer (node clock, exact); how long after is the executor's
            # pace (beside busy loops the timer ran 160 ms of node time late, 32 ms of wall)
            assert deadline_ms - 1e-3 <= node_ms, d
        elif msg == 'solver busy' or msg.startswith('no fresh'):
            assert status == 'fallback_zero' and mu == 0.0 and node_ms == 0.0, d
        else:
            assert status in ('optimal', 'best_feasible') and int(d['iterations']) >= 1, d
            # (a solve that ends after the deadline but before its timer ran is published by
            # the solver: seen beside busy loops, 1000 ms of node time for a 900-ms deadline)
        if 'deadline' in msg or msg == 'solver busy':
            seen_misses += 1
            assert int(d['deadline_misses']) >= seen_misses, (seen_misses, d)
    # vs the headless simulation (the README's 10 cm), always, over the span where the stack
    # decided as the simulation does: up to the first tick not solved within its deadline at
    # its whole second (a tick the deadline or a busy solver decided publishes the rule's mu,
    # a late one applies mu late: the runs part from there, once by 0.49 m). A status whose
    # counters are 0 says no tick up to it was a miss; a tick whose status this observer did
    # not get ends the span at its time.
    end = float(t[-1])
    for i, d in enumerate(ticks_seen):
        tt = float(d['tick_time'])
        if i == 0 and int(d['deadline_misses']) + int(d['fallbacks']) > 0:
            end = 0.0  # a miss before the first status seen
            break
        if i > 0 and int(d['ticks']) != int(ticks_seen[i - 1]['ticks']) + 1:
            end = min(end, float(ticks_seen[i - 1]['tick_time']) + 1.0)
            break
        solved = 'deadline' not in d['message'] and d['status'] in ('optimal', 'best_feasible')
        on_time = float(d['publish_delay_node_ms']) <= deadline_ms + 20.0 + 1e-3
        # one period after the tick before (+ one /clock step; a starved timer ticks late:
        # 2.4, 3.1, 4.1 s seen; the first period starts whenever the timer was created)
        period_ok = i < 2 or abs(tt - float(ticks_seen[i - 1]['tick_time']) - 1.0) <= 0.021
        if not (solved and on_time and period_ok):
            end = min(end, tt)
            break
    print(f"planner: {diag['deadline_misses']} deadline misses, {diag['fallbacks']} fallbacks "
          f"in {diag['ticks']} ticks; compared with the simulation over [0, {end:.2f}] s")
    span = t <= end + 1e-9
    assert t[0] == 0.0 and span[0]
    assert err[span].max() < 0.10, (err[span].max(), t[span][err[span].argmax()])  # m
    # this observer's mu subscription may match the planner late (seen: 3 s of wall time on an
    # idle machine); from its first mu on, it must get every tick's
    # (as many as the planner published over that span, which may skip a few periods, above)
    mt = [t for t, _ in obs.rec.mu]
    skipped = 101 - int(diag['ticks'])
    assert mt and len(mt) >= (mt[-1] - mt[0]) - 1 - skipped, (len(mt), skipped, mt[:3], mt[-3:])
    # the plant published every odometry period of the run (t = 0 included), whatever the
    # observer received
    pl = obs.diagnostics('/vessel_plant')[-1]
    assert int(pl[c.published_key('/odom')]) >= 100 * 50, pl
    ap = obs.diagnostics('/autopilot')[-1]
    # Theorem 1 at every step (the autopilot's own count), and Delta within [Delta1, Delta2]
    assert ap['violations_at_steps'] == '0', ap
    deltas = [d for _, d in obs.rec.delta]
    assert deltas and min(deltas) >= DELTA1 - 1e-9 and max(deltas) <= DELTA2 + 1e-9
    if longest > MU_TIMEOUT + 0.021:
        assert int(ap['mu_timeouts']) > 0, ('a tick gap beyond mu_timeout not handled', ap)
    # the plant's odometry is never refused for what it says (the gate, the content): a
    # message the autopilot drops is one its clock saw too old or in the future (the pace:
    # /clock and odom travel apart), counted and named
    assert ap['odom_implausible'] == '0' and ap['unusable_states'] == '0', ap
    if ap['odom_dropped'] != '0':
        assert re.search(r' s (old|in the future) \(limit ', ap['last_odom_drop']), ap


def test_stack_10s_in_real_time_matches_simulation(procs: Processes, spin: Spin,
                                                   tmp_path: Path) -> None:
    t, y, err, _ = run_and_compare(procs, spin, tmp_path, rtf=1.0, duration=10.0)
    assert err.max() < 0.05  # m
    assert y[-1] < 3.3  # on its way (the simulation: y(10) = 3.13 m from 4 m)
