"""Faults over real DDS (issue 5, part 1): kill -9 the planner, the autopilot, the plant.

The stack runs on simulated time (the plant publishes /clock at :data:`RTF` x real time) as
scripts/run_stack.sh runs it; every timeout is read from config/guidance.yaml and every bound
below is in simulated seconds, with a generous margin for the diagnostics period (1 s) and
scheduling. Observations come from the test's observer node (private context, own domain).
"""

from __future__ import annotations

import math
import time

import pytest
from fault_helpers import RTF, StackFactory, config_value, diag_where, plant_time_at, \
    sim_time_params, wait_or_fail, wait_sim

from los_mpc_guidance.tools.stack_bench import Observer

pytestmark = pytest.mark.dds

#: wall-clock bound of any single wait (s): start-up of a node is ~1-3 s on this machine
START_S = 60.0
#: simulated seconds of slack on top of a timeout: one diagnostics period + scheduling
SLACK = 1.5


def _wall(sim_s: float) -> float:
    """A wall-clock bound for ``sim_s`` simulated seconds (x3, + 10 s: loaded machine)."""
    return 3.0 * sim_s / RTF + 10.0


def test_planner_killed_autopilot_holds_delta_vessel_converges_planner_resumes(
        make_stack: StackFactory, observer: Observer) -> None:
    stack = make_stack(sim_time_params())
    stack.start_all()
    obs = observer
    # kill while the planner is raising Delta (paper run: Delta leaves Delta1 at ~20 s), so that
    # the held Delta lies inside (Delta1, Delta2), where held and clamped differ
    wait_sim(obs, stack, 24.0, START_S)
    wait_or_fail(lambda: obs.count('guidance/mu') >= 20, _wall(2.0), 'mu from the planner', stack)
    pids = {n: stack[n].pid for n in ('vessel_plant', 'autopilot')}
    mu_timeout = float(config_value(stack, 'autopilot', 'mu_timeout'))

    stack['mpc_planner'].kill9()
    wall_kill = time.time()  # after the kill: nothing it sends can be stamped later
    at_kill = plant_time_at(obs, stack, wall_kill)  # the plant's own time at the kill
    t_kill, y_kill = at_kill.value[3], at_kill.value[0]
    # mu timeouts before the kill (free-running on a loaded machine, a late mu can time out)
    n_to = max((d.num('mu_timeouts') for d in obs.diag('autopilot') if d.stamp <= t_kill),
               default=0.0)
    timed_out = lambda d: d.stamp > t_kill and d.num('mu_timeouts') > n_to  # noqa: E731
    wait_or_fail(lambda: diag_where(obs, 'autopilot', timed_out) is not None,
                 _wall(mu_timeout + SLACK), 'autopilot reports the mu timeout', stack)
    first = diag_where(obs, 'autopilot', timed_out)
    # noticed within its timeout (the last mu came at most 1 s = one planner period before the
    # kill), and not before
    assert first.stamp <= t_kill + mu_timeout + SLACK, (first.stamp, t_kill)
    assert first.stamp >= t_kill - 1.0 + mu_timeout - SLACK, (first.stamp, t_kill)
    assert first.num('mu_applied') == 0.0 and 'mu timed out' in first.message
    held_since = time.time()  # the timeout has happened: from now on Delta is held

    # the vessel converges on the held Delta (Theorem 1 with mu = 0)
    wait_sim(obs, stack, t_kill + 45.0, _wall(45.0))
    assert stack.dead() == ['mpc_planner'], stack.logs()
    # by DDS source timestamps: a loaded observer may still be taking samples sent earlier
    deltas = [s.value for s in obs.samples('guidance/delta') if s.src >= held_since]
    assert len(deltas) > 100 and max(deltas) == min(deltas), 'Delta not held with mu = 0'
    delta1 = float(config_value(stack, '/**', 'stability.delta1'))
    assert deltas[0] > delta1, (deltas[0], 'killed too late: Delta already back at Delta1')
    y_end = obs.last('odom').value[0]
    assert abs(y_end) < 0.3 and abs(y_end) < 0.5 * abs(y_kill), (y_kill, y_end)
    assert not [s for s in obs.samples('guidance/mu') if s.src > wall_kill], \
        'mu published while the planner was dead'
    ap = obs.last_diag('autopilot')
    assert ap.num('mu_timeouts') == n_to + 1 and ap.num('violations_at_steps') == 0, ap.values

    # restart the planner only: it resumes, the autopilot takes its mu again
    t_restart = time.monotonic()
    stack.start('mpc_planner')
    wait_or_fail(lambda: obs.count('guidance/mu', t_restart) >= 3, START_S,
                 'mu from the restarted planner', stack)
    wait_or_fail(lambda: diag_where(obs, 'autopilot', lambda d: 'mu timed out' not in d.message,
                                    t_restart) is not None,
                 _wall(2.0 * SLACK), 'autopilot takes the restarted planner\'s mu', stack)
    # it plans again from the held Delta
    plan = [d for d in obs.diag('mpc_planner', t_restart) if 'status' in d.values]
    assert any(d.values['status'] in ('optimal', 'best_feasible') for d in plan), \
        [(d.values.get('status'), d.message) for d in plan]
    assert obs.last_diag('autopilot').num('mu_timeouts') == n_to + 1
    assert {n: stack[n].pid for n in pids} == pids and all(stack[n].alive() for n in pids)
    assert stack['vessel_plant'].starts == stack['autopilot'].starts == 1


def test_autopilot_killed_plant_zeroes_commands_restarted_autopilot_picks_up(
        make_stack: StackFactory, observer: Observer) -> None:
    stack = make_stack(sim_time_params())
    stack.start_all()
    obs = observer
    cmd_timeout = float(config_value(stack, 'vessel_plant', 'cmd_timeout'))
    y0 = float(config_value(stack, 'vessel_plant', 'initial.y'))
    # let the vessel get well away from its initial state (y = 4 m -> ~3 m)
    wait_sim(obs, stack, 12.0, START_S)
    wait_or_fail(lambda: (d := obs.last_diag('vessel_plant')) is not None
                 and d.message == 'running' and d.num('thrust_surge') != 0.0,
                 _wall(2.0), 'plant running on fresh commands', stack)
    planner_pid = stack['mpc_planner'].pid

    stack['autopilot'].kill9()
    wall_kill = time.time()  # after the kill: nothing it sends can be stamped later
    killed = time.monotonic()
    t_kill = plant_time_at(obs, stack, wall_kill).value[3]  # the plant's own time at the kill
    zero = lambda d: (d.num('cmd_timeouts') >= 1 and d.num('thrust_surge') == 0.0  # noqa: E731
                      and d.num('thrust_rudder') == 0.0)
    wait_or_fail(lambda: diag_where(obs, 'vessel_plant', zero, killed) is not None,
                 _wall(cmd_timeout + SLACK), lambda: 'plant zeroes its commands; its diagnostics '
                 f'since: {[(d.stamp, d.message) for d in obs.diag("vessel_plant", killed)]}',
                 stack)
    first = diag_where(obs, 'vessel_plant', zero, killed)
    assert first.stamp <= t_kill + cmd_timeout + SLACK, (first.stamp, t_kill)
    assert 'no fresh command' in first.message
    # uncommanded for a while: the state moves on (surge decays)
    wait_sim(obs, stack, t_kill + 3.0, _wall(3.0))
    later = [d for d in obs.diag('vessel_plant', killed) if d.stamp > first.stamp]
    assert later and all(d.num('thrust_surge') == 0.0 and d.num('thrust_rudder') == 0.0
                         for d in later)

    restarted = time.monotonic()
    stack.start('autopilot')
    wait_or_fail(lambda: obs.count('guidance/cross_track_error', restarted) >= 5, START_S,
                 'cross-track error from the restarted autopilot', stack)
    y_new = obs.samples('guidance/cross_track_error', restarted)[0]
    # computed from the plant's current odometry (exactly one of the messages it published
    # since the restart), not from the initial state nor from anything before the kill; the
    # observer's own odometry may lag the autopilot's on a loaded machine (it had the
    # odometry up to 1 s before y_new's source), so wait until it holds that source stamp
    wait_or_fail(lambda: any(s.src >= y_new.src for s in obs.samples('odom', restarted)),
                 _wall(5.0), "the observer's odometry up to the restarted autopilot's first",
                 stack)
    fresh = [s for s in obs.samples('odom', restarted) if s.src <= y_new.src]
    assert any(abs(s.value[0] - y_new.value) <= 1e-12 for s in fresh), \
        (y_new.value, [s.value[0] for s in fresh[-5:]])
    y_state = fresh[-1].value[0]
    assert abs(y_new.value - (-y0)) > 0.5, (y_new.value, y0)
    wait_or_fail(lambda: diag_where(obs, 'vessel_plant', lambda d: d.message == 'running'
                                    and d.num('thrust_surge') != 0.0, restarted) is not None,
                 _wall(2.0 * SLACK), 'plant on fresh commands again', stack)
    # and keeps steering to the path
    wait_sim(obs, stack, obs.sim_now() + 20.0, _wall(20.0))
    y_end = obs.last('odom').value[0]
    assert abs(y_end) < 0.7 * abs(y_state), (y_state, y_end)
    assert stack['mpc_planner'].pid == planner_pid and not stack.dead(), stack.logs()
    assert math.isfinite(y_end)


def test_plant_restarted_autopilot_and_planner_recover_on_their_own(
        make_stack: StackFactory, observer: Observer) -> None:
    stack = make_stack(sim_time_params())
    stack.start_all()
    obs = observer
    y0 = -float(config_value(stack, 'vessel_plant', 'initial.y'))  # paper y: + to starboard
    # Delta is off its bound Delta1 from ~20 s on (see the planner test)
    wait_sim(obs, stack, 24.0, START_S)
    pids = {n: stack[n].pid for n in ('autopilot', 'mpc_planner')}
    y_before = obs.last('odom').value[0]
    assert abs(y_before - y0) > 1.0, (y_before, y0)

    stack['vessel_plant'].kill9()
    wall_kill = time.time()  # after the kill: nothing it sends can be stamped later
    # the plant is the clock: with it gone, nothing ticks. A node may still finish the ticks of
    # the odometry and /clock it had already taken (depth-1 queues: a few; on a loaded machine
    # a starved autopilot sent one 1 s after the kill, L6), then the streams stop: wait until
    # the observer has had nothing new for 2 s, then watch 2 s more. By DDS source timestamps.
    ticked = ('cmd/surge', 'guidance/mu')
    newest = lambda: max((s.recv for t in ticked for s in obs.samples(t)),  # noqa: E731
                         default=0.0)
    wait_or_fail(lambda: time.monotonic() - newest() > 2.0, 30.0,
                 'the autopilot and the planner to stop without the plant', stack)
    after = lambda topic: [s for s in obs.samples(topic) if s.src > wall_kill]  # noqa: E731
    assert len(after('cmd/surge')) <= 5 and len(after('guidance/mu')) <= 2, \
        (after('cmd/surge'), after('guidance/mu'))
    quiet = {t: len(obs.samples(t)) for t in ticked}
    time.sleep(2.0)
    assert {t: len(obs.samples(t)) for t in ticked} == quiet, 'ticks without the plant'
    t_kill = obs.sim_now()  # the last odometry the plant sent (received by now)

    restarted = time.monotonic()
    wall_restart = time.time()  # sent after this: by DDS source timestamps (below)
    stack.start('vessel_plant')  # a fresh process: time from 0, the initial state again
    # what was sent after the restart, by source timestamp: a loaded observer can still take a
    # sample computed before the kill after this point (once: y = 1.60 m, the old state)
    def since_restart(topic: str) -> list:
        return [s for s in obs.samples(topic, restarted) if s.src > wall_restart]
    wait_or_fail(lambda: len(since_restart('guidance/cross_track_error')) >= 50, START_S,
                 'commands computed from the restarted plant', stack)
    new_odom = since_restart('odom')
    assert new_odom[0].value[3] < t_kill, 'the restarted plant did not start a new time base'
    y_new = since_restart('guidance/cross_track_error')
    # the autopilot steers from the new plant's state (initial y), not from the old one
    assert abs(y_new[0].value - y0) < 0.05, (y_new[0].value, y0)
    wait_or_fail(lambda: diag_where(obs, 'vessel_plant', lambda d: d.message == 'running'
                                    and d.num('thrust_surge') != 0.0, restarted) is not None,
                 _wall(2.0 * SLACK), 'restarted plant on fresh commands', stack)
    # the planner ticks on the new clock and plans again (from the Delta the autopilot held)
    # (the first ticks after the restart may end without a solve - no fresh odometry yet, or,
    # on a loaded machine, at the wall-clock deadline: the rule says 0 then; so wait for a
    # solved tick, not for a count of ticks)
    def plan() -> list:
        return [d for d in obs.diag('mpc_planner', restarted) if 'status' in d.values]
    wait_or_fail(lambda: any(d.values['status'] in ('optimal', 'best_feasible') for d in plan()),
                 _wall(12.0), lambda: 'a solved planner tick on the new clock: '
                 f'{[(d.values["status"], d.message) for d in plan()]}', stack)
    assert all(d.stamp < t_kill for d in plan()), [d.stamp for d in plan()]
    # and the vessel heads for the path again
    wait_sim(obs, stack, new_odom[0].value[3] + 15.0, _wall(15.0))
    y_end = obs.last('odom').value[0]
    assert abs(y_end) < abs(y0) - 0.5, (y0, y_end)
    assert {n: stack[n].pid for n in pids} == pids and not stack.dead(), stack.logs()
    assert stack['autopilot'].starts == stack['mpc_planner'].starts == 1
