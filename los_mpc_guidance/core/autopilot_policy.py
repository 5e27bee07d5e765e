"""The autopilot node's decisions, without ROS: what the node does around the controller.

:class:`~.controller.GuidanceController` holds the laws (LOS (6), the autopilot (4)-(5), the
Delta integration with the clamp of Theorem 1); this module holds the node's policy around it,
so that the node only converts messages and publishes:

- :func:`decode_mu_stamped`: a ``guidance/mu_stamped`` record (``contract.RECORDS``) as
  ``(stamp, mu, leg)``, or None for a record too short or with a leg that is not a whole
  number >= 0;
- :func:`delta_after`: the Delta published on ``guidance/delta``, after this step's mu is
  applied (22b, :func:`.laws.delta_step`);
- :func:`los_point`: the LOS point, Delta ahead of the vessel's projection on the leg;
- :func:`setpoints_usable`: whether a step's heading reference is handed on;
- :func:`timer_steps`: whether the node's timer makes a control step;
- :class:`CommandWait`: in lockstep, the step whose commands wait for its instant's mu;
- :func:`state_record`, :func:`shown_route`: the ``guidance/state`` record and the route shown;
- :func:`status_due`: when a step sends a ``/diagnostics`` status;
- :class:`EveryNth`: the ``guidance/los_point`` divider (about ``viz_rate``);
- :class:`AutopilotCounts` and :func:`status`: the node's own counters and the ``/diagnostics``
  problems and values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from .. import contract
from . import laws
from .controller import ControlOutput, GuidanceController, GuidanceSnapshot
from .guidance import StraightPath
from .route import Route

#: texts of controller events logged at info (a recovery), the others as throttled warnings
RECOVERY_EVENTS = ('arriving again', 'no longer bite')


@dataclass(frozen=True)
class MuSample:
    """One ``guidance/mu_stamped`` record: the instant (s), mu (m/s) and the leg it is for
    (None: an older record without the leg field)."""

    stamp: float
    mu: float
    leg: int | None = None


def decode_mu_stamped(data: Sequence[float]) -> MuSample | None:
    """``guidance/mu_stamped`` (``stamp_s, mu, ..., leg``) as a :class:`MuSample`; None for a
    record of fewer than 2 fields, or whose leg (field 4) is not a whole number >= 0."""
    if len(data) < 2:
        return None
    leg: int | None = None
    if len(data) >= 5:
        raw = data[4]
        if not (math.isfinite(raw) and raw >= 0.0 and raw == int(raw)):
            return None
        leg = int(raw)
    return MuSample(float(data[0]), float(data[1]), leg)


def delta_after(out: ControlOutput, period: float) -> float:
    """The lookahead after this step's mu is applied over one control period, m:
    ``Delta + T mu`` (22b)."""
    return laws.delta_step(out.delta, period, out.mu_applied)


def los_point(line: StraightPath, x: float, y: float, delta: float) -> tuple[float, float]:
    """The LOS point of (6): ``delta`` m ahead of the projection of (x, y) (NED, m) on ``line``,
    as NED (north, east), m."""
    along, _ = line.errors(x, y)
    return line.point(along + delta)


def setpoints_usable(out: ControlOutput) -> bool:
    """Whether the step's heading reference can be handed to another controller: commanded,
    with a finite psi_d and psi_d_dot (else only a speed setpoint of 0)."""
    return out.commanded and math.isfinite(out.psi_d) and math.isfinite(out.psi_d_dot)


def timer_steps(trigger: str, lockstep: bool, odom_stamp: float | None, now: float,
                odom_timeout: float) -> bool:
    """Whether the timer makes a control step at ``now`` (s): always with ``trigger: timer``;
    with ``odom`` (and in lockstep) only when odometry has gone stale (older than
    ``odom_timeout`` s, or none yet: zero commands), and in lockstep not once odometry has
    come (the plant holds time until this node answers)."""
    if trigger != 'odom':
        return True
    if odom_stamp is not None and now - odom_stamp <= odom_timeout:
        return False
    return not (lockstep and odom_stamp is not None)


class CommandWait:
    """Lockstep: the control instant whose commands wait for the planner's mu of that instant
    (a planner instant, a leg switch). A newer odometry ends the wait; the mu of that stamp
    releases it."""

    def __init__(self) -> None:
        #: the stamp (s) whose mu is awaited, None when nothing waits
        self.stamp: float | None = None

    def hold(self, stamp: float) -> None:
        self.stamp = stamp

    def on_odometry(self, stamp: float) -> None:
        """A good odometry at ``stamp``: a wait for an older step's mu ends (dropped)."""
        if self.stamp is not None and not contract.same_stamp(self.stamp, stamp):
            self.stamp = None

    def release(self, stamp: float) -> bool:
        """A mu for ``stamp`` has come: True if it is the one awaited (the wait ends)."""
        if self.stamp is not None and contract.same_stamp(self.stamp, stamp):
            self.stamp = None
            return True
        return False


def waits_for_mu(lockstep: bool, with_planner: bool, mu_due: bool, switched: bool) -> bool:
    """In lockstep with a planner, the commands of a planner instant and of a leg switch (the
    planner ticks at once for the new leg) wait for that instant's mu."""
    return lockstep and with_planner and (mu_due or switched)


def state_record(snap: GuidanceSnapshot, line: StraightPath) -> tuple[float, ...]:
    """The ``guidance/state`` record of a step (``contract.RECORDS``): stamp (s), Delta (m),
    the previous mu (m/s), y (m), the leg and whether it switched, y_int (s), and the active
    line (NED x0, y0 in m, course in rad), for the planner's solve for the leg followed."""
    return (snap.stamp, snap.delta, snap.mu_prev, snap.cross_track, float(snap.leg),
            1.0 if snap.switched else 0.0, snap.y_int, line.x0, line.y0, line.course)


def shown_route(route: Route | None, line: StraightPath, shown_m: float
                ) -> list[tuple[float, float]]:
    """The NED points of ``guidance/route_active``: the route's waypoints, or the first
    ``shown_m`` m of the line (no route)."""
    if route is not None:
        return list(route.waypoints)
    return [line.point(0.0), line.point(shown_m)]


def status_due(now: float, last: float, period: float) -> bool:
    """A ``/diagnostics`` status at a control step: ``period`` s after the last one, and at
    once after a clock jump back."""
    return not 0.0 <= now - last < period


class EveryNth:
    """True for the first of every ``n`` calls (the 1st, the (n+1)th, ...)."""

    def __init__(self, n: int) -> None:
        self.n = max(1, int(n))
        self.calls = 0

    @classmethod
    def for_rates(cls, rate: float, wanted: float) -> 'EveryNth':
        """About ``wanted`` Hz out of calls at ``rate`` Hz."""
        return cls(int(round(rate / wanted)))

    def __call__(self) -> bool:
        self.calls += 1
        return self.calls % self.n == 1 % self.n


@dataclass
class AutopilotCounts:
    """The node's own counters: odometry its checks dropped, routes on ``guidance/route``."""

    odom_dropped: int = 0
    last_drop_reason: str = ''
    route_accepted: int = 0
    route_rejected: int = 0
    last_route_rejection: str = ''
    #: the last rejection, until a route is accepted again ('' none)
    route_problem: str = ''

    def dropped(self, reason: str) -> None:
        self.odom_dropped += 1
        self.last_drop_reason = reason

    def rejected(self, reason: str) -> None:
        self.route_rejected += 1
        self.last_route_rejection = self.route_problem = reason

    def accepted(self) -> None:
        self.route_accepted += 1
        self.route_problem = ''


def status(ctl: GuidanceController, counts: AutopilotCounts, legs: int
           ) -> tuple[list[str], list[tuple[str, object]]]:
    """The ``/diagnostics`` problems (a WARN when any) and values of the autopilot: the
    controller's counters and flags, the node's (``counts``), ``legs`` of the route."""
    st = ctl.status
    problems = []
    if st.odom_stale:
        problems.append('no good odometry: zero commands')
    if st.mu_stale:
        problems.append('mu timed out: mu = 0')
    if counts.route_problem:
        problems.append(f'route rejected: {counts.route_problem}')
    values: list[tuple[str, object]] = [
        ('delta', ctl.delta), ('mu_applied', st.mu_applied),
        ('mu_commanded', st.mu_commanded), ('clamped_steps', st.clamped_steps),
        ('violations_at_steps', ctl.violations_at_steps), ('steps', ctl.steps),
        ('mu_timeouts', st.mu_timeouts), ('mu_dropped', st.mu_dropped),
        ('odom_dropped', counts.odom_dropped), ('odom_implausible', st.odom_implausible),
        ('odom_timeouts', st.odom_timeouts), ('unusable_states', st.nonfinite_commands),
        ('thrust_saturated', st.thrust_saturated),
        ('clock_jumps', st.clock_jumps), ('delta_clamped', st.delta_clamped),
        ('last_odom_drop', counts.last_drop_reason or '-'), ('ticks', st.ticks),
        ('leg', ctl.leg), ('legs', legs),
        ('leg_switches', st.leg_switches), ('mu_wrong_leg', st.mu_wrong_leg),
        ('route_finished', st.route_finished), ('y_int', ctl.y_int),
        ('route_accepted', counts.route_accepted), ('route_rejected', counts.route_rejected),
        ('last_route_rejection', counts.last_route_rejection or '-')]
    return problems, values
