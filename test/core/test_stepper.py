"""The plant's scheduler (core/stepper.py), ROS-free: time is an argument, the graph a dict.

Each rule of the lockstep plant is driven here by events at chosen wall times: the start barrier
(pass, wait, start anyway, refuse, progress), the step when every answer is in, the hold on a
recorder that lags, the watchdog (naming the node, cut or free run), the catch-up bound when
following the node clock, and the end of the run.
"""

from __future__ import annotations

import pytest

from los_mpc_guidance.contract import CMD_STAMPED, MU_STAMPED, format_ready
from los_mpc_guidance.core import stepper as st
from los_mpc_guidance.errors import ParameterError

#: the handshake writers, as the graph names them
PUBS = {CMD_STAMPED: ['autopilot'], MU_STAMPED: ['mpc_planner']}
#: a barrier graph in lockstep with every writer and reader matched
FULL = st.Graph(3, frozenset({'autopilot', 'mpc_planner', 'mcap_recorder'}), odom_matched=3,
                cmd_publishers=1, mu_publishers=1)


def lockstep(pubs: dict[str, list[str]] | None = None, **kw: object) -> st.Stepper:
    """A lockstep scheduler at 50 Hz, dt 0.005 s (4 steps a period), planner period 0.04 s."""
    graph = PUBS if pubs is None else pubs
    args: dict[str, object] = dict(lockstep=True, mu_period=0.04, timeout=10.0, dt=0.005,
                                   odom_rate=50.0, publishers=lambda topic: graph.get(topic, []))
    args.update(kw)
    return st.Stepper(**args)  # type: ignore[arg-type]


def kinds(actions: list[st.Action]) -> list[str]:
    return [type(a).__name__ for a in actions]


def logs(actions: list[st.Action], level: str | None = None) -> list[str]:
    return [a.text for a in actions if isinstance(a, st.Log) and level in (None, a.level)]


def started(s: st.Stepper, now: float = 0.0) -> float:
    """Through the settle time to the first step (t = 0 published); the wall time reached."""
    assert s.poll(now, [st.Tick()]) == []  # the barrier is open, the settle begins
    acts = s.poll(now + st.SETTLE_S, [st.Tick()])
    assert acts == [st.Publish(0.0, status=False)]
    return now + st.SETTLE_S


def answer(s: st.Stepper, now: float, t_u: float = 1.0, t_r: float = 2.0,
           mu: bool | None = None) -> list[st.Action]:
    """The commands (and at a planner instant the mu) for the step under way."""
    stamp = s.gate.stamp
    out = s.poll(now, [st.Commands(stamp, t_u, t_r)])
    if mu if mu is not None else not s.gate.mu_in:
        out += s.poll(now, [st.Mu(stamp)])
    return out


# --- the start barrier ----------------------------------------------------------------------
def test_the_barrier_holds_until_every_node_is_ready_then_starts() -> None:
    s = st.Stepper(wait_for_ready={'autopilot'}, wait_for_subscribers=1)
    g = st.Graph(1, frozenset({'autopilot'}))
    assert s.waiting
    assert s.poll(1.0, [g, st.Tick()]) == []  # not announced: held, nothing published
    assert s.waiting and s.ticks == 0
    acts = s.poll(2.0, [st.Announced(format_ready('autopilot', True)), g, st.Tick()])
    # impostors checked before the start; then t = 0 itself
    assert kinds(acts) == ['CheckImpostors', 'Log', 'Publish']
    assert logs(acts, 'info') == ['1 odom subscribers (autopilot); ready: autopilot: '
                                  'simulated time starts']
    assert acts[-1] == st.Publish(0.0, status=False) and not s.waiting
    acts = s.poll(2.2, [st.Tick()])
    assert acts == [st.Integrate(None, 0.0, 4), st.Publish(0.02)]


def test_the_barrier_says_what_it_waits_for_every_5_s_then_starts_anyway() -> None:
    s = st.Stepper(wait_for_nodes={'autopilot', 'mpc_planner'}, wait_timeout=12.0)
    g = st.Graph(1, frozenset({'autopilot'}))
    notes = [logs(s.poll(t, [g, st.Tick()])) for t in (1.0, 5.0, 6.0, 10.0, 12.0)]
    assert notes[0] == [] and notes[2] == [] and notes[4] == []
    assert notes[1] == ["start barrier: 5 s; odom subscribers 1 of 0; missing nodes: "
                        "['mpc_planner']; not ready: -"]
    assert len(notes[3]) == 1 and notes[3][0].startswith('start barrier: 10 s')
    acts = s.poll(12.5, [g, st.Tick()])
    assert kinds(acts) == ['CheckImpostors', 'Log', 'Publish']
    assert logs(acts, 'warning') == ["starting after 12.5 s with 1 of 0 odom subscribers; "
                                     "missing nodes: ['mpc_planner']; not ready: []: "
                                     "simulated time starts"]
    assert not s.waiting


def test_a_recorded_run_is_refused_once_its_barrier_made_no_progress() -> None:
    s = st.Stepper(wait_for_ready={'autopilot', st.RECORDER}, wait_timeout=30.0)
    g = st.Graph(0)
    assert s.poll(0.0, [g, st.Tick()]) == []
    # progress at 20 s (the autopilot announces): the stall counts from there, not from 0
    s.poll(20.0, [st.Announced(format_ready('autopilot', True)), g, st.Tick()])
    assert [a for a in s.poll(45.0, [g, st.Tick()]) if not isinstance(a, st.Log)] == []
    assert not s.finished
    acts = s.poll(50.5, [g, st.Tick()])
    assert kinds(acts) == ['Refuse'] and s.finished
    text = acts[0].text  # type: ignore[union-attr]
    assert text.startswith('run refused: mcap_recorder not ready, and the start barrier made no '
                           'progress for wait_timeout = 30.0 s')
    assert "not ready: ['mcap_recorder']" in text and 'waited 50.5 s' in text
    assert s.poll(51.0, [g, st.Tick()]) == []  # nothing after the end


def test_the_lockstep_barrier_waits_for_every_handshake_match() -> None:
    s = lockstep(wait_for_ready={'autopilot'})
    s.poll(0.0, [st.Announced(format_ready('autopilot', True))])
    lame = st.Graph(1, frozenset({'autopilot'}), odom_matched=0, cmd_publishers=0,
                    mu_publishers=0, unnamed=('/cmd/stamped',))
    acts = s.poll(5.0, [lame, st.Tick()])
    assert logs(acts) == ["start barrier: 5 s; odom subscribers 1 of 0; missing nodes: -; not "
                          "ready: ['cmd/stamped publisher', 'guidance/mu_stamped publisher', "
                          "'odom matched by 0 of 1 readers', 'the name of a publisher of "
                          "/cmd/stamped']"]
    assert s.waiting
    acts = s.poll(6.0, [FULL, st.Tick()])
    assert kinds(acts) == ['CheckImpostors', 'Log'] and not s.waiting
    assert s.poll(6.0 + st.SETTLE_S - 0.01, [st.Tick()]) == []  # the matches settle first
    assert s.poll(6.0 + st.SETTLE_S, [st.Tick()]) == [st.Publish(0.0, status=False)]


def test_the_barrier_needs_the_graph() -> None:
    s = st.Stepper(wait_for_subscribers=1)
    with pytest.raises(ValueError, match='needs a Graph event'):
        s.poll(0.0, [st.Tick()])


# --- stepping -------------------------------------------------------------------------------
def test_a_step_is_integrated_only_when_every_answer_is_in() -> None:
    s = lockstep()
    now = started(s)
    assert s.poll(now, [st.Commands(0.0, 1.0, 2.0)]) == []  # t = 0: a planner instant
    assert s.poll(now, [st.Mu(0.02)]) == []  # another step's mu answers nothing
    acts = s.poll(now, [st.Mu(0.0)])
    assert acts == [st.Integrate((1.0, 2.0), 0.0, 4), st.Publish(0.02)]
    assert s.sim_time == pytest.approx(0.02) and s.ticks == 1
    # t = 0.02 is no planner instant: the commands alone complete it (mu first works too)
    assert answer(s, now, 3.0, 4.0) == [st.Integrate((3.0, 4.0), 0.02, 4), st.Publish(0.04)]
    assert s.poll(now, [st.Mu(0.04)]) == []
    assert kinds(s.poll(now, [st.Commands(0.04, 0.0, 0.0)])) == ['Integrate', 'Publish']


def test_a_non_finite_command_steps_with_zero_and_is_counted() -> None:
    s = lockstep(with_planner=False)
    now = started(s)
    acts = s.poll(now, [st.Commands(0.0, float('nan'), 1.0)])
    assert acts[0] == st.Integrate((0.0, 0.0), 0.0, 4) and s.gate.dropped == 1


def test_short_records_and_other_announcements_are_no_events() -> None:
    assert st.Commands.of([0.0, 1.0]) is None and st.Mu.of([0.0]) is None
    assert st.Commands.of([0.02, 1.0, 2.0, 9.0]) == st.Commands(0.02, 1.0, 2.0)
    s = lockstep(wait_for_ready={'autopilot'})
    s.poll(0.0, [st.Announced('autopilot is ready'), None, FULL, st.Tick()])
    assert s.waiting  # not an announcement: still held
    s.poll(0.1, [st.Announced(format_ready('autopilot', True)), FULL, st.Tick()])
    assert not s.waiting


def test_answers_are_ignored_outside_lockstep() -> None:
    s = st.Stepper()
    assert s.poll(0.0, [st.Commands(0.0, 1.0, 1.0), st.Mu(0.0)]) == []


# --- the recorder's back-pressure -----------------------------------------------------------
def test_a_planner_instant_waits_for_the_recorder_then_goes_on() -> None:
    s = lockstep(wait_for_ready={st.RECORDER}, with_planner=False)
    s.poll(0.0, [st.Announced(format_ready(st.RECORDER, True, ('vessel_plant',))), FULL,
                 st.Tick()])
    now = started(s, 0.0)
    assert s.records
    assert kinds(answer(s, now)) == ['Integrate', 'Publish']  # 0.02: no planner instant
    # 0.04 is one: the recorder must have written up to 0.0, and has written nothing
    assert kinds(answer(s, now)) == ['Integrate']
    assert s.poll(now + 0.5, [st.Recorded(-0.01)]) == []  # still short of 0.0
    assert s.poll(now + 0.6, [st.Recorded(0.0)]) == [st.Publish(0.04)]
    assert s.gate.active and s.gate.stamp == pytest.approx(0.04)


def test_a_recorder_that_lags_is_named_then_left_behind_after_the_timeout() -> None:
    s = lockstep(wait_for_ready={st.RECORDER}, with_planner=False, timeout=4.0)
    s.poll(0.0, [st.Announced(format_ready(st.RECORDER, True, ('vessel_plant',))), FULL,
                 st.Tick()])
    now = started(s, 0.0)
    answer(s, now)
    assert kinds(answer(s, now)) == ['Integrate']  # held at 0.04
    assert s.poll(now + 0.9, [st.Tick()]) == []
    acts = s.poll(now + 1.2, [st.Tick()])
    assert logs(acts, 'warning') == ['lockstep: waiting 1.2 s for mcap_recorder (it has written '
                                     'up to t = -1.00 s)']
    assert s.poll(now + 2.0, [st.Tick()]) == []  # named once
    acts = s.poll(now + 4.5, [st.Tick()])
    assert logs(acts, 'error') == ['lockstep: mcap_recorder is more than lockstep.timeout = 4.0 '
                                   's behind: running on without waiting for it (the bag audit '
                                   'will say what is missing)']
    assert acts[-1] == st.Publish(0.04) and s.recorder_dropped
    answer(s, now + 5.0)
    assert kinds(answer(s, now + 5.0)) == ['Integrate', 'Publish']  # 0.08: no more waiting


# --- the watchdog -----------------------------------------------------------------------------
def test_a_silent_node_is_named_after_1_s_and_the_run_cut_after_the_timeout() -> None:
    s = lockstep(with_planner=False, duration=70.0)
    now = started(s)
    answer(s, now)  # t = 0.02 under way
    assert s.poll(now + 1.0, [st.Tick()]) == []
    acts = s.poll(now + 1.5, [st.Tick()])
    assert logs(acts, 'warning') == ['lockstep: waiting 1.5 s for autopilot (cmd/stamped for '
                                     't = 0.02 s)']
    assert acts[1] == st.Status(0.02, 'autopilot (cmd/stamped for t = 0.02 s)')
    assert s.poll(now + 2.0, [st.Tick()]) == []  # named once
    assert s.poll(now + 10.0, [st.Tick()]) == []  # not more than lockstep.timeout yet
    acts = s.poll(now + 10.01, [st.Tick()])
    assert acts == [st.Status(0.02, 'autopilot (cmd/stamped for t = 0.02 s)', error=True),
                    st.Cut('run cut at t = 0.02 of 70.0 s: autopilot answered no step for '
                           '10.0 s (lockstep.timeout; no cmd/stamped for t = 0.02 s)')]
    assert s.finished and s.poll(now + 11.0, [st.Tick(), st.Commands(0.02, 0, 0)]) == []


def test_at_a_planner_instant_the_planner_is_named_too() -> None:
    s = lockstep()
    now = started(s)
    acts = s.poll(now + 10.5, [st.Tick()])
    cut = acts[-1]
    assert isinstance(cut, st.Cut)
    assert cut.text == ("run cut at t = 0.0 s: autopilot answered no step for 10.0 s "
                        "(lockstep.timeout; no cmd/stamped for t = 0.00 s; at this planner "
                        "instant it waits for mpc_planner's guidance/mu_stamped, which has not "
                        "come either)")
    s = lockstep()
    now = started(s)
    s.poll(now, [st.Commands(0.0, 0.0, 0.0)])  # the commands are in, the mu is not
    acts = s.poll(now + 10.5, [st.Tick()])
    assert acts[-1] == st.Cut('run cut at t = 0.0 s: mpc_planner answered no step for 10.0 s '
                              '(lockstep.timeout; no guidance/mu_stamped for t = 0.00 s)')


def test_a_node_that_left_the_graph_is_named_as_last_seen() -> None:
    graph = dict(PUBS)
    s = lockstep(graph, with_planner=False)
    now = started(s)  # the writers are remembered at the first step
    graph[CMD_STAMPED] = []
    acts = s.poll(now + 1.5, [st.Tick()])
    assert logs(acts) == ['lockstep: waiting 1.5 s for autopilot (cmd/stamped for t = 0.00 s; '
                          'it has left the graph)']
    acts = s.poll(now + 10.5, [st.Tick()])
    assert acts[-1].text.endswith(  # type: ignore[union-attr]
        'no cmd/stamped for t = 0.00 s; it has left the graph)')
    s = lockstep({}, with_planner=False)
    now = started(s)
    acts = s.poll(now + 10.5, [st.Tick()])
    assert acts[-1].text.startswith(  # type: ignore[union-attr]
        'run cut at t = 0.0 s: the publisher of cmd/stamped (none seen) answered no step')


def test_free_run_on_timeout_leaves_lockstep_for_a_steady_step() -> None:
    s = lockstep(with_planner=False, on_timeout='free_run', real_time_factor=2.0, duration=1.0,
                 cmd_timeout=0.25)
    now = started(s)
    s.poll(now + 1.5, [st.Tick()])  # named
    acts = s.poll(now + 10.5, [st.Tick()])
    assert kinds(acts) == ['Status', 'Log', 'FreeRun']
    assert logs(acts, 'error') == ['lockstep left at t = 0.0 of 1.0 s: autopilot answered no '
                                   'step for 10.0 s (lockstep.timeout; no cmd/stamped for t = '
                                   '0.00 s); running on freely (zero commands after '
                                   'cmd_timeout = 0.25 s)']
    assert acts[-1] == st.FreeRun(0.01)  # 1 / (50 Hz x 2)
    assert not s.lockstep_on and not s.finished
    assert s.poll(now + 10.6, [st.Commands(0.0, 1.0, 1.0)]) == []  # answers count no more
    assert s.poll(now + 10.6, [st.Tick()]) == [st.Publish(0.0, status=False)]
    assert s.poll(now + 10.7, [st.Tick()]) == [st.Integrate(None, 0.0, 4), st.Publish(0.02)]


# --- following the node clock -----------------------------------------------------------------
def test_following_the_node_clock_catches_up_at_most_one_second() -> None:
    clock = st.FollowClock(0.005, 100.0)
    assert clock.steps(100.0125) == 2  # 2.5 steps: 2, the half carried
    assert clock.steps(100.015) == 1
    assert clock.steps(105.0) == int(st.MAX_CATCH_UP_S / 0.005)  # a 5 s stall: 1 s of it
    assert clock.steps(104.0) == 0  # the clock jumped back: restart from there
    assert clock.steps(104.02) == 4


def test_following_ends_at_the_duration() -> None:
    s = st.Stepper(publish_clock=False, duration=0.04)
    clock = st.FollowClock(0.005, 10.0)
    assert s.follow(clock, 10.02) == [st.Integrate(None, 10.02, 4),
                                      st.Publish(10.02, clock=False)]
    acts = s.follow(clock, 10.04)
    assert acts[-1] == st.Finish('simulated 0.040 s (duration = 0.04 s): stopping', 2.0)
    assert s.finished and s.ticks == 2
    assert s.signal_note() is None  # another clock: nothing to say


# --- the end of the run -----------------------------------------------------------------------
def test_lockstep_ends_when_the_last_step_is_answered_without_integrating_past_it() -> None:
    s = lockstep(with_planner=False, duration=0.04, timeout=7.0)
    now = started(s)
    answer(s, now)
    assert s.signal_note() == 'run end: stopped by a signal at t = 0.02 s of 0.04'
    assert kinds(answer(s, now)) == ['Integrate', 'Publish']  # t = 0.04 published
    acts = answer(s, now)  # its answer is part of the run
    assert acts == [st.Finish('simulated 0.040 s (duration = 0.04 s): stopping', 7.0)]
    assert s.finished and s.ticks == 2 and s.signal_note() is None
    assert s.idle_waiting() is None


def test_free_running_ends_after_publishing_the_duration() -> None:
    s = st.Stepper(duration=0.04, timeout=7.0)
    s.poll(0.0, [st.Tick()])
    assert kinds(s.poll(0.02, [st.Tick()])) == ['Integrate', 'Publish']
    acts = s.poll(0.04, [st.Tick()])
    assert acts[-1] == st.Finish('simulated 0.040 s (duration = 0.04 s): stopping',
                                 st.ACK_WAIT_S)  # free-running: the timeout does not count
    assert s.poll(0.06, [st.Tick()]) == []


def test_what_holds_the_plant_is_named_in_its_idle_status() -> None:
    s = lockstep(wait_for_ready={'autopilot'})
    assert s.idle_waiting() == 'the start barrier (simulated time held at 0)'
    s.poll(0.0, [st.Announced(format_ready('autopilot', True)), FULL, st.Tick()])
    assert s.idle_waiting() == ''  # between the barrier and the first step
    started(s, 0.0)
    assert s.idle_waiting() == 'commands'
    s.poll(0.4, [st.Commands(0.0, 0.0, 0.0)])
    assert s.idle_waiting() == 'mu'


def test_the_status_says_what_holds_or_troubles_the_plant() -> None:
    assert st.plant_status(1.0) == (st.OK, 'running')
    # stale commands warn only once the plant has stepped (before, nobody has commanded yet)
    assert st.plant_status(0.0, stale=['surge']) == (st.OK, 'no fresh command on cmd/surge '
                                                            '(using 0)')
    assert st.plant_status(2.0, stale=['surge', 'rudder'], stepped=True) == (
        st.WARN, 'no fresh command on cmd/surge, cmd/rudder (using 0)')
    assert st.plant_status(2.0, 'commands', stale=['surge']) == (
        st.WARN, 'lockstep: waiting for commands')
    assert st.plant_status(2.0, 'autopilot', error=True) == (
        st.ERROR, 'lockstep: waiting for autopilot')
    assert st.plant_status(69.98, stale=['surge'], stepped=True, done=True) == (
        st.WARN, 'finished: simulated 69.98 s')
    assert st.plant_status(3.0, foreign=['a foreign publisher of /cmd/surge']) == (
        st.ERROR, 'a foreign publisher of /cmd/surge; running')


def test_lockstep_needs_the_plant_to_be_the_clock() -> None:
    with pytest.raises(ParameterError, match='lockstep.enabled needs publish_clock: true'):
        st.Stepper(publish_clock=False, lockstep=True)


def test_names_drops_blanks() -> None:
    assert st.names(' autopilot, ,mpc_planner,') == {'autopilot', 'mpc_planner'}
