"""The plant's scheduler, ROS-free: when simulated time starts, steps, waits and ends.

The ``vessel_plant`` node translates what happens (its timer fired, ``cmd/stamped``,
``guidance/mu_stamped``, ``stack/recorded``, ``stack/ready``, what the graph shows) into the
events below and passes them, with the wall time ``now`` (s, one monotonic clock), to
:meth:`Stepper.poll`; the answer is a list of actions (integrate, publish, a status, a log line,
the end of the run) the node carries out in order. Nothing here reads a clock.

``publish_clock: true``: the plant *is* the clock; each step integrates ``1 / odom_rate``
simulated seconds (simulated time from 0 in whole nanoseconds, :mod:`.timebase`):

- free-running: each timer tick (every ``1 / (odom_rate * real_time_factor)`` wall s) is a step;
- lockstep: the step of ``t_k`` is integrated once its answers are in (:class:`~.lockstep.StepGate`:
  ``cmd/stamped`` for ``t_k`` and, at a planner instant, that tick's mu). A step that waits more
  than 1 s names the node it waits for; after ``timeout`` wall s the run is cut (:class:`Cut`,
  ``on_timeout: stop``) or runs on free (:class:`FreeRun`). With the recorder in the barrier,
  each planner instant also waits until the recorder has written the run up to one planner
  period before it (``stack/recorded``): a slow recorder slows the run instead of losing
  messages; after ``timeout`` the run goes on without it.

Start barrier: simulated time stays at 0 and nothing is published until ``odom`` has
``wait_for_subscribers`` subscribers, each of ``wait_for_nodes`` subscribes to it and each of
``wait_for_ready`` has announced ``ready`` (:func:`~.lockstep.barrier_missing`; in lockstep also
every handshake writer and reader matched), or ``wait_timeout`` wall s have passed; a recorded run
is refused instead (:func:`~los_mpc_guidance.runend.barrier_verdict`). Lockstep then lets the
matches settle :data:`SETTLE_S` s before the first step.

``publish_clock: false``: :class:`FollowClock` integrates the node clock's elapsed time in whole
``dt`` steps. Every way to end names the simulated time reached (:mod:`los_mpc_guidance.runend`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Iterable, Sequence, Union

from .. import contract as c
from ..errors import ParameterError
from ..runend import (FINISHED, PLANT_DONE_STATUS, barrier_verdict, cut_line, fmt_s,
                      left_lockstep_line, refused_line, signalled_line)
from . import timebase
from .lockstep import StepGate, barrier_missing, on_grid

#: the recorder's node name (its ``stack/recorded`` back-pressures a lockstep run)
RECORDER = 'mcap_recorder'
#: wall s between the start barrier and the first lockstep step: every handshake reader has
#: matched its writer; the writers' side of those matches gets a moment too (a DDS match
#: completes on both sides separately)
SETTLE_S = 0.3
#: s of wall time the plant waits at the end for its readers' acknowledgements (free-running;
#: in lockstep, at least ``lockstep.timeout``)
ACK_WAIT_S = 2.0
#: wall s a lockstep step waits before the node it waits for is named (log and status)
BLAME_AFTER_S = 1.0
#: wall s between the start barrier's notes of what it waits for
HOLD_NOTE_S = 5.0
#: following the node clock: at most this much simulated time (s) is caught up after a stall
MAX_CATCH_UP_S = 1.0
#: the slack of the duration test, s
_EPS = 1e-9


# --- events ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Tick:
    """The scheduler's timer fired (lockstep: the watch, every 0.05 s; free-running: a step)."""


@dataclass(frozen=True)
class Commands:
    """``cmd/stamped``: the commands (N, N m) computed from the odometry stamped ``stamp`` (s)."""

    stamp: float
    t_u: float
    t_r: float

    @classmethod
    def of(cls, data: Sequence[float]) -> Commands | None:
        """From the record ``[stamp, T_u, T_r, ...]`` (None if it is shorter)."""
        return cls(float(data[0]), float(data[1]), float(data[2])) if len(data) >= 3 else None


@dataclass(frozen=True)
class Mu:
    """``guidance/mu_stamped``: the planner's tick stamped ``stamp`` (s)."""

    stamp: float

    @classmethod
    def of(cls, data: Sequence[float]) -> Mu | None:
        """From the record ``[stamp, mu, ...]`` (None if it is shorter)."""
        return cls(float(data[0])) if len(data) >= 2 else None


@dataclass(frozen=True)
class Recorded:
    """``stack/recorded``: the recorder has written the run up to ``t`` (simulated s)."""

    t: float


@dataclass(frozen=True)
class Announced:
    """A ``stack/ready`` announcement (:func:`~los_mpc_guidance.contract.format_ready`; a text
    of another shape is ignored)."""

    text: str


@dataclass(frozen=True)
class Graph:
    """What the graph shows the start barrier: ``odom``'s subscriber count and the nodes among
    them; in lockstep also the readers matched by ``odom``'s writer, the writers matched by the
    ``cmd/stamped`` and ``guidance/mu_stamped`` readers, and the trusted inputs whose writer is
    not settled yet (``with_gid``: pinned by GID, else named in the graph)."""

    subscribers: int
    present: frozenset[str] = frozenset()
    odom_matched: int = 0
    cmd_publishers: int = 0
    mu_publishers: int = 0
    unnamed: tuple[str, ...] = ()
    with_gid: bool = False


Event = Union[Tick, Commands, Mu, Recorded, Announced, Graph, None]


# --- actions --------------------------------------------------------------------------------
@dataclass(frozen=True)
class Log:
    """A log line; ``level``: ``'info'``, ``'warning'`` or ``'error'``."""

    level: str
    text: str


@dataclass(frozen=True)
class Integrate:
    """Integrate ``steps`` steps of ``dt`` with ``thrust`` (N, N m); None: the held commands at
    ``t`` (s, the simulated time the step starts from)."""

    thrust: tuple[float, float] | None
    t: float
    steps: int


@dataclass(frozen=True)
class Publish:
    """Publish the odometry of ``t`` (s), with ``clock`` ``/clock`` first; with ``status`` a
    periodic status (when ``diagnostics_period`` has passed) after it."""

    t: float
    status: bool = True
    clock: bool = True


@dataclass(frozen=True)
class Status:
    """A status now: at ``t`` (s), naming what the plant ``waiting`` for; ``error``: level ERROR."""

    t: float
    waiting: str
    error: bool = False


@dataclass(frozen=True)
class CheckImpostors:
    """Check for a second node of a stack node's name (it ends the run)."""


@dataclass(frozen=True)
class Refuse:
    """End: the start barrier refuses the run (exit 2)."""

    text: str


@dataclass(frozen=True)
class Cut:
    """End: the run is cut (exit 1)."""

    text: str


@dataclass(frozen=True)
class FreeRun:
    """Lockstep is left: from now on the timer is a free-running step every ``period`` wall s."""

    period: float


@dataclass(frozen=True)
class Finish:
    """End: the duration is simulated (exit 0) once the readers acknowledged the last samples,
    waiting at most ``ack_wait`` wall s; ``text`` is the end line."""

    text: str
    ack_wait: float


Action = Union[Log, Integrate, Publish, Status, CheckImpostors, Refuse, Cut, FreeRun, Finish]


#: the levels of a status (diagnostic_msgs/DiagnosticStatus)
OK, WARN, ERROR = 0, 1, 2


def plant_status(t: float, waiting: str = '', stale: Iterable[str] = (), stepped: bool = False,
                 foreign: Iterable[str] = (), error: bool = False,
                 done: bool = False) -> tuple[int, str]:
    """The level and message of the plant's status at ``t`` (s): what it ``waiting`` for (WARN),
    else the commands gone ``stale`` (WARN once it ``stepped``; they are used as 0), else
    ``running``; after the run ``finished: simulated T s``; ``foreign`` publishers and impostors
    first (ERROR), as is a timeout (``error``)."""
    stale, foreign = list(stale), list(foreign)
    lvl = ERROR if error or foreign else WARN if (stale and stepped) or waiting else OK
    if done:
        msg = f'{PLANT_DONE_STATUS}: simulated {fmt_s(t)} s'
    elif waiting:
        msg = f'lockstep: waiting for {waiting}'
    elif stale:
        msg = 'no fresh command on ' + ', '.join(f'cmd/{k}' for k in stale) + ' (using 0)'
    else:
        msg = 'running'
    return lvl, '; '.join(foreign + [msg])


def names(text: str) -> set[str]:
    """The names of a comma-separated list (blanks dropped)."""
    return {n.strip() for n in text.split(',') if n.strip()}


class FollowClock:
    """``publish_clock: false``: the node clock's elapsed time (s) in whole ``dt`` steps, the
    remainder carried; at most :data:`MAX_CATCH_UP_S` after a stall; a clock that jumps back
    (simulated time reset) restarts the count from there (the state is kept)."""

    def __init__(self, dt: float, t0: float) -> None:
        self.dt, self.t0, self.last, self.carry = dt, t0, t0, 0.0

    def steps(self, t: float) -> int:
        """The number of ``dt`` steps to integrate at node time ``t`` (s)."""
        elapsed = t - self.last
        self.last = t
        if elapsed < 0.0:
            self.carry = 0.0
            elapsed = 0.0
        total = min(self.carry + elapsed, MAX_CATCH_UP_S)
        n = int(total / self.dt + 1e-9)
        self.carry = total - n * self.dt
        return n


class Stepper:
    """The plant's schedule (see the module docstring); times in s, wall times of one monotonic
    clock. ``publishers(topic)`` names the nodes publishing ``topic`` now (not the plant)."""

    def __init__(self, *, publish_clock: bool = True, lockstep: bool = False,
                 mu_period: float = 1.0, with_planner: bool = True, timeout: float = 10.0,
                 on_timeout: str = 'stop', dt: float = 0.005, odom_rate: float = 50.0,
                 real_time_factor: float = 1.0, duration: float = 0.0, cmd_timeout: float = 0.5,
                 wait_for_subscribers: int = 0, wait_for_nodes: Iterable[str] = (),
                 wait_for_ready: Iterable[str] = (), wait_timeout: float = 30.0,
                 own_name: str = 'vessel_plant', start: float = 0.0,
                 publishers: Callable[[str], list[str]] = lambda topic: []) -> None:
        if lockstep and not publish_clock:
            raise ParameterError('lockstep.enabled needs publish_clock: true (the plant holds '
                                 'the clock while it waits)')
        self.publish_clock, self.lockstep_on = publish_clock, lockstep
        self.lockstep, self.timeout, self.on_timeout = lockstep, timeout, on_timeout
        self.mu_period, self.duration, self.cmd_timeout = mu_period, duration, cmd_timeout
        self.free_period = 1.0 / (odom_rate * real_time_factor)
        self.steps_per_tick = int(round(1.0 / (odom_rate * dt)))
        self.wait_for_subscribers, self.wait_timeout = wait_for_subscribers, wait_timeout
        self.wait_nodes, self.wait_ready = set(wait_for_nodes), set(wait_for_ready)
        self.own_name, self._publishers = own_name, publishers
        self.gate = StepGate(mu_period, with_planner)
        self.ticks = 0
        self.finished = False
        self._period_ns = timebase.period_ns(odom_rate)
        #: simulated time held at 0 by the start barrier
        self.waiting = publish_clock and (wait_for_subscribers > 0 or bool(self.wait_nodes)
                                          or bool(self.wait_ready))
        self._ready: dict[str, c.Ready] = {}
        self._graph: Graph | None = None
        self._wait_start = start
        #: what the start barrier last waited for, and since when (wall s): its progress
        self._gaps: list[str] | None = None
        self._gaps_since = start
        self._next_hold_note = HOLD_NOTE_S
        self._started = False  # free-running: odometry of t = 0 published
        self._settle_until: float | None = None
        #: back-pressure: what the recorder has written (s), since when a step is held for it
        #: (wall s), and whether it was given up on (``timeout``)
        self.recorded = -1.0
        self._held_since: float | None = None
        self.recorder_dropped = False
        self._blamed = ''
        self._known_pubs: dict[str, list[str]] = {}

    @classmethod
    def of(cls, settings: Any, lockstep: Any, **kw: Any) -> Stepper:
        """From the plant's settings (``nodes.plant_params.PlantSettings``) and its
        ``lockstep.*`` (``nodes.params.LockstepParams``), read by attribute; ``kw``: the rest
        (``own_name``, ``start``, ``publishers``)."""
        s, ls = settings, lockstep
        return cls(publish_clock=s.publish_clock, lockstep=ls.enabled, mu_period=ls.mu_period,
                   with_planner=ls.with_planner, timeout=ls.timeout, on_timeout=ls.on_timeout,
                   dt=s.dt, odom_rate=s.odom_rate, real_time_factor=s.real_time_factor,
                   duration=s.duration, cmd_timeout=s.cmd_timeout,
                   wait_for_subscribers=s.wait_for_subscribers,
                   wait_for_nodes=names(s.wait_for_nodes), wait_for_ready=names(s.wait_for_ready),
                   wait_timeout=s.wait_timeout, **kw)

    # --- state ----------------------------------------------------------------------------
    @property
    def sim_time(self) -> float:
        """Simulated time of the state (``publish_clock``), s."""
        return timebase.ns_seconds(self.ticks * self._period_ns)

    @property
    def started(self) -> bool:
        """A step was integrated, or the first is under way."""
        return self.ticks > 0 or self.gate.active

    @property
    def records(self) -> bool:
        """The recorder back-pressures the run (lockstep, the recorder in ``wait_for_ready``)."""
        return self.lockstep and RECORDER in self.wait_ready

    def idle_waiting(self) -> str | None:
        """What holds the plant, for the status while nothing steps (None once finished)."""
        if self.finished:
            return None
        if self.waiting:
            return 'the start barrier (simulated time held at 0)'
        if self.lockstep_on and self.gate.active:
            return self.gate.missing() or ''
        return ''

    def signal_note(self) -> str | None:
        """The end line after a signal (nothing when following another clock or finished)."""
        if not self.publish_clock or self.finished:
            return None
        return signalled_line(self.sim_time, self.duration)

    # --- the entry points -------------------------------------------------------------------
    def poll(self, now: float, events: Iterable[Event] = ()) -> list[Action]:
        """Take ``events`` at wall time ``now`` (None: no event); the actions to carry out, in
        order."""
        out: list[Action] = []
        for e in events:
            if self.finished:  # the run has ended: nothing more happens
                break
            if e is None:
                continue
            if isinstance(e, Graph):
                self._graph = e
            elif isinstance(e, Announced):
                r = c.parse_ready(e.text)
                if r is not None:
                    self._ready[r.node] = r
            elif isinstance(e, Tick):
                if self.lockstep_on:
                    self._watch(now, out)
                elif self.publish_clock:
                    self._free_tick(now, out)
            elif isinstance(e, Commands):
                if self.lockstep_on and self.gate.on_commands(e.stamp, e.t_u, e.t_r):
                    self._advance(now, out)
            elif isinstance(e, Mu):
                if self.lockstep_on and self.gate.on_mu(e.stamp):
                    self._advance(now, out)
            elif isinstance(e, Recorded):
                self.recorded = max(self.recorded, e.t)
                if self._held_since is not None and not self._recorder_behind():
                    self._held_since = None
                    self._publish_step(now, out)
        return out

    def follow(self, clock: FollowClock, t: float) -> list[Action]:
        """``publish_clock: false``: the timer fired at node time ``t`` (s)."""
        out: list[Action] = [Integrate(None, t, clock.steps(t)), Publish(t, clock=False)]
        self.ticks += 1
        self._finish(t - clock.t0, out)
        return out

    # --- the start barrier ----------------------------------------------------------------
    def _not_ready(self, g: Graph) -> list[str]:
        out = barrier_missing(self._ready, self.wait_ready, self.own_name)
        if self.lockstep:
            if g.odom_matched < len(self.wait_ready):
                out.append(f'odom matched by {g.odom_matched} of {len(self.wait_ready)} readers')
            if g.cmd_publishers == 0:
                out.append('cmd/stamped publisher')
            if self.gate.with_planner and g.mu_publishers == 0:
                out.append('guidance/mu_stamped publisher')
            # the trusted writer of each input pinned (writer GIDs), or every writer named in
            # the graph (without them its answers would be dropped)
            out += [(f'the trusted writer of {t} pinned' if g.with_gid else
                     f'the name of a publisher of {t}') for t in g.unnamed]
        return out

    def _barrier(self, now: float, out: list[Action]) -> bool:
        """True while simulated time is held at 0 (the start barrier)."""
        if not self.waiting:
            return False
        g = self._graph
        if g is None:
            raise ValueError('Stepper: the start barrier needs a Graph event with the Tick')
        n, want = g.subscribers, self.wait_for_subscribers
        missing = sorted(self.wait_nodes - g.present)
        not_ready = sorted(self._not_ready(g))
        waited = now - self._wait_start
        gaps = not_ready + missing + ([f'odom subscribers {n} of {want}'] if n < want else [])
        if gaps != self._gaps:  # progress: what the barrier waits for has changed
            self._gaps, self._gaps_since = gaps, now
        verdict = barrier_verdict(gaps, waited, self.wait_timeout,
                                  RECORDER if RECORDER in self.wait_ready else None,
                                  stalled=now - self._gaps_since)
        if verdict == 'refuse':
            self.finished = True
            out.append(Refuse(refused_line(
                f'{RECORDER} not ready, and the start barrier made no progress for wait_timeout '
                f'= {fmt_s(self.wait_timeout)} s (a recorded run does not start without its '
                f'recorder; not ready: {not_ready}; missing nodes: {missing or "-"}; odom '
                f'subscribers {n} of {want}; waited {waited:.1f} s)')))
            return True
        if verdict != 'start' and waited >= self._next_hold_note:
            self._next_hold_note += HOLD_NOTE_S
            out.append(Log('info', f'start barrier: {waited:.0f} s; odom subscribers {n} of '
                                   f'{want}; missing nodes: {missing or "-"}; not ready: '
                                   f'{not_ready or "-"}'))
        if verdict == 'wait':
            return True
        # a node of this stack's name seen now refuses the run before its first step
        out.append(CheckImpostors())
        self.waiting = False
        if verdict != 'start':
            out.append(Log('warning', f'starting after {waited:.1f} s with {n} of {want} odom '
                                      f'subscribers; missing nodes: {missing}; not ready: '
                                      f'{not_ready}: simulated time starts'))
        else:
            out.append(Log('info', f'{n} odom subscribers ({", ".join(sorted(g.present))}); '
                                   f'ready: {", ".join(sorted(self.wait_ready)) or "-"}: '
                                   'simulated time starts'))
        return False

    # --- stepping ---------------------------------------------------------------------------
    def _free_tick(self, now: float, out: list[Action]) -> None:
        """Free-running on /clock: one odometry period per timer tick."""
        if self._barrier(now, out):
            return  # nothing is published before the barrier: a bag holds the whole run
        if not self._started:  # the first tick after the barrier: t = 0 itself
            self._started = True
            out.append(Publish(self.sim_time, status=False))
            return
        self._integrate(None, out)
        out.append(Publish(self.sim_time))
        self._finish(self.sim_time, out)

    def _integrate(self, thrust: tuple[float, float] | None, out: list[Action]) -> None:
        out.append(Integrate(thrust, self.sim_time, self.steps_per_tick))
        self.ticks += 1

    def _finish(self, elapsed: float, out: list[Action]) -> bool:
        d = self.duration
        if not (d > 0.0 and elapsed >= d - _EPS):
            return False
        self.finished = True
        # reliable delivery needs the writer alive until its readers have the last samples
        # (bounded: a killed reader never acknowledges); in lockstep as long as a step may
        # wait for its answer, since a reader kept busy (by a flood of foreign samples on
        # its topic, say) may hold the run's last samples for that long
        out.append(Finish(FINISHED.format(t=elapsed, d=d),
                          max(ACK_WAIT_S, self.timeout if self.lockstep else 0.0)))
        return True

    def _begin_step(self, now: float) -> None:
        """Wait for the answers to the odometry of the current simulated time."""
        self._blamed = ''
        self.gate.begin(self.sim_time, now)

    def _publish_step(self, now: float, out: list[Action]) -> None:
        self._begin_step(now)  # before publishing: the answers to it may come at once
        out.append(Publish(self.sim_time))

    def _advance(self, now: float, out: list[Action]) -> None:
        if not self.gate.complete:
            return
        thrust = self.gate.close()
        # the last step is answered too (its commands and mu are part of the run), and nothing
        # is integrated past the duration
        if self._finish(self.sim_time, out):
            return
        self._integrate(thrust, out)
        if self._recorder_behind():
            self._held_since = now  # published once it has caught up
            return
        self._publish_step(now, out)

    def _recorder_behind(self) -> bool:
        """At each planner instant the recorder must have written the run up to one planner
        period before it (``stack/recorded``)."""
        if not self.records or self.recorder_dropped:
            return False
        t = self.sim_time
        return on_grid(t, self.mu_period) and self.recorded < t - self.mu_period - 1e-6

    # --- the lockstep watch ------------------------------------------------------------------
    def _watch(self, now: float, out: list[Action]) -> None:
        """The start barrier, then who the step waits for, and the timeout."""
        if self.ticks == 0 and not self.gate.active:  # no odometry before the barrier
            if self._barrier(now, out):
                return
            if self._settle_until is None:
                self._settle_until = now + SETTLE_S
            if now < self._settle_until:
                return
            for topic in (c.CMD_STAMPED, c.MU_STAMPED):
                self._node_of(topic, '')  # remember who answers, to name them if they die
            self._begin_step(now)
            out.append(Publish(self.sim_time, status=False))
            return
        if self._held_since is not None:
            self._watch_recorder(now, out)
            return
        missing = self.gate.missing()
        if not missing:
            return
        stamp = self.gate.stamp
        # at a planner instant the autopilot's commands wait for the planner's mu: with neither
        # in, the planner is named too (it may be the one that did not answer)
        also = ('' if missing != 'commands' or self.gate.mu_in else
                f'; at this planner instant it waits for {self._names_of(c.MU_STAMPED)}\'s '
                f'guidance/mu_stamped, which has not come either')
        who = (self._node_of(c.CMD_STAMPED, f'cmd/stamped for t = {stamp:.2f} s' + also)
               if missing == 'commands' else
               self._node_of(c.MU_STAMPED, f'guidance/mu_stamped for t = {stamp:.2f} s'))
        waited = self.gate.waited(now)
        if waited > BLAME_AFTER_S and who != self._blamed:
            self._blamed = who
            out += [Log('warning', f'lockstep: waiting {waited:.1f} s for {who}'),
                    Status(self.sim_time, who)]
        if waited <= self.timeout:
            return
        topic = c.CMD_STAMPED if missing == 'commands' else c.MU_STAMPED
        why = (f'{self._names_of(topic)} answered no step for {fmt_s(self.timeout)} s '
               f'(lockstep.timeout; no {topic} for t = {stamp:.2f} s' + also
               + ('; it has left the graph)' if 'left the graph' in who else ')'))
        out.append(Status(self.sim_time, who, error=True))
        if self.on_timeout == 'stop':
            self.finished = True
            out.append(Cut(cut_line(self.sim_time, self.duration, why)))
            return
        out.append(Log('error', left_lockstep_line(self.sim_time, self.duration, why)
                       + f' (zero commands after cmd_timeout = {self.cmd_timeout} s)'))
        self.lockstep_on = False
        self.waiting = False
        out.append(FreeRun(self.free_period))

    def _watch_recorder(self, now: float, out: list[Action]) -> None:
        assert self._held_since is not None
        waited = now - self._held_since
        if waited > BLAME_AFTER_S and self._blamed != RECORDER:
            self._blamed = RECORDER
            out.append(Log('warning', f'lockstep: waiting {waited:.1f} s for {RECORDER} (it has '
                                      f'written up to t = {self.recorded:.2f} s)'))
        if waited > self.timeout:
            out.append(Log('error', f'lockstep: {RECORDER} is more than lockstep.timeout = '
                                    f'{self.timeout} s behind: running on without waiting for it '
                                    '(the bag audit will say what is missing)'))
            self.recorder_dropped = True
            self._held_since = None
            self._publish_step(now, out)

    def _names_of(self, topic: str) -> str:
        """The node(s) that answer on ``topic`` (the last seen, if they have left the graph)."""
        self._node_of(topic, '')
        known = self._known_pubs.get(topic)
        return ', '.join(known) if known else f'the publisher of {topic} (none seen)'

    def _node_of(self, topic: str, what: str) -> str:
        """Who publishes ``topic`` (the last publishers seen, if they have left the graph)."""
        found = sorted(set(self._publishers(topic)) - {self.own_name})
        if found:
            self._known_pubs[topic] = found
            return f'{", ".join(found)} ({what})'
        known = self._known_pubs.get(topic)
        if known:
            return f'{", ".join(known)} ({what}; it has left the graph)'
        return f'a publisher of {topic} (none seen; {what})'

