"""The guidance controller: LOS (6) + autopilot (4)-(5) + Delta integration, one step at a time.

:class:`GuidanceController` holds everything the autopilot does between two control instants,
with time passed as an argument (the node clock's seconds, or a stamp): the newest odometry and
mu with their times, Delta and the mu applied, input freshness (``odom_timeout``,
``mu_timeout``), clock jumps and the per-step clamp of Theorem 1. The ``autopilot`` node wraps it
(converting messages, publishing what :meth:`~GuidanceController.control` returns); the headless
simulation calls the same methods, so a fault case (stale odometry, a stale mu, a clock jump) is a
deterministic core test.

One control instant ``t_k`` is two calls:

1. :meth:`~GuidanceController.advance` moves Delta to ``t_k`` with the mu applied over
   ``(t_{k-1}, t_k)`` (``Delta_k = Delta_{k-1} + (t_k - t_{k-1}) mu_{k-1}``, (22b)) and returns
   the :class:`GuidanceSnapshot` at ``t_k`` - what the planner solves from;
2. :meth:`~GuidanceController.control` picks ``mu_k`` (the newest fresh mu, 0 after
   ``mu_timeout``, clamped to the admissible interval of (11)-(12) for one nominal period unless
   paper-faithful) and evaluates (4)-(6) at ``(y_k, Delta_k, mu_k)``; the commands are
   saturated to the vessel's actuator limits (``max_thrust_u``, ``max_thrust_r``, counted in
   ``thrust_saturated``).

In lockstep (``mu_period`` set) :meth:`~GuidanceController.mu_due` says when a planner tick's mu
must arrive before step 2.

**Routes** (:mod:`.route`): ``path`` may be a :class:`~.route.Route`. The controller then holds
a :class:`~.route.RouteTracker`; :meth:`~GuidanceController.advance` applies the switching rule
to the odometry in use, and everything downstream (the LOS (6), the clamp of (11)-(12), the
autopilot) uses the active leg, so each leg is the paper's straight path. At a switch
(``GuidanceSnapshot.switched``, also at a new route): Delta is kept (continuous and inside
[Delta1, Delta2], a box that does not depend on y); the mu in force, chosen for the old leg,
is replaced by 0 (admissible at every y while Delta is in the box) until a mu for the new leg
arrives - a mu tagged with another leg (``on_mu(..., leg=)``) is dropped; the per-step clamp
evaluates (11)-(12) at the new leg's y from the switch instant on; the ILOS integral is reset.
The caller ticks the planner at once (the headless loop solves at the switch instant). At the
end of the route ``route.end_of_route: stop`` gives zero thrust commands from then on.

**Integral LOS** (``guidance.mode: ilos``, :func:`~.guidance.ilos_reference`): the integral
state y_int (s) is integrated like Delta, ``y_int_k = y_int_{k-1} + (t_k - t_{k-1})
y_int_dot_{k-1}`` with the rate of the last commanded step (held without odometry), and reset
at each leg switch. The per-step clamp of (11)-(12) is evaluated at the error the LOS law acts
on, ``e = y + sigma y_int`` (:func:`~.guidance.los_error`; ``e = y`` in LOS mode), as the
planner's MPC and its checks are.

Hard invariants, at every step and in both modes (``clamp_per_step`` false relaxes only the
clamp to the admissible interval): Delta in [Delta1, Delta2] (11), by a hard clamp that only
bites in paper-faithful mode (counted in ``delta_clamped``), and ``|mu| <= Delta_bar`` (12)
(:class:`~.stability.DeltaIntegrator`; a step where it bites counts in ``clamped_steps``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..errors import InputError, ParameterError
from .frames import NedState
from .guidance import Autopilot, GuidanceParams, StraightPath, los_error
from .model import VesselModel
from .plausibility import OdometryGate, PlausibilityParams
from .route import Route, RouteTracker
from .rules import require_bool
from .stability import DeltaIntegrator, StabilitySet


@dataclass(frozen=True)
class ControllerSettings:
    """Timing of the controller (s).

    ``period`` is the nominal control period: the per-step clamp keeps Delta + period mu inside
    [Delta1, Delta2], and a step after a stall integrates at most ``max_catch_up`` periods.
    ``mu_period`` (lockstep only) is the planner's period: a mu stamped with each multiple of it
    is awaited before that instant's commands.
    """

    period: float = 0.02
    clamp_per_step: bool = True
    mu_timeout: float = 2.5
    odom_timeout: float = 0.5
    max_catch_up: int = 5
    mu_period: float | None = None

    def __post_init__(self) -> None:
        require_bool('clamp_per_step', self.clamp_per_step)
        for name in ('period', 'mu_timeout', 'odom_timeout'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and v > 0.0 and not math.isnan(v)):
                raise ParameterError(f'{name} = {v!r} must be a number > 0')
        if self.mu_period is not None and not (math.isfinite(self.mu_period)
                                               and self.mu_period > 0.0):
            raise ParameterError(f'mu_period = {self.mu_period!r} must be > 0')


@dataclass(frozen=True)
class GuidanceSnapshot:
    """The guidance state at ``stamp``: Delta there (m), the mu applied over the interval that
    ended there (m/s) and the cross-track error of the odometry in use (m; NaN without one).
    The payload of ``guidance/state``. On a route: the active leg's index and whether it
    became active at this instant (``switched``: the planner should tick at once), and the
    cross-track error on that leg; ``y_int`` is the ILOS integral state (s; 0 in LOS mode)."""

    stamp: float
    delta: float
    mu_prev: float
    cross_track: float
    leg: int = 0
    switched: bool = False
    y_int: float = 0.0


@dataclass(frozen=True)
class ControlOutput:
    """One control instant's result. ``commanded`` is False when there was no fresh odometry,
    or the control law could not use it (a state beyond the float range; counted in
    ``nonfinite_commands``), or the route has ended with ``end_of_route: stop`` (``stopped``):
    then the thrusts are 0 and Delta is held. Every field but
    ``cross_track`` and ``odom_stamp`` (NaN without odometry) is finite."""

    stamp: float
    thrust_u: float  # N
    thrust_r: float  # N m
    delta: float  # m, the Delta of (6) at this instant
    mu_applied: float  # m/s, over the next interval
    mu_commanded: float  # m/s, before the clamp
    cross_track: float  # m (NaN without odometry)
    commanded: bool
    odom_stamp: float  # stamp of the odometry used (NaN without one)
    saturated: bool = False  # the actuator limits bit (vessel.max_thrust_u / max_thrust_r)
    leg: int = 0  # the active leg of a route (0 on a single path)
    stopped: bool = False  # end of route with end_of_route 'stop': zero thrust, not commanded
    y_int: float = 0.0  # s, the ILOS integral state at this instant (0 in LOS mode)
    #: the heading reference of (6) (ILOS: of its integral law), NED psi_d in rad, and its
    #: rate psi_d_dot in rad/s (NaN when not commanded): the setpoints for another autopilot
    psi_d: float = math.nan
    psi_d_dot: float = math.nan


@dataclass
class ControllerStatus:
    """Counters and flags for diagnostics."""

    ticks: int = 0
    clamped_steps: int = 0
    delta_clamped: int = 0
    mu_timeouts: int = 0
    mu_dropped: int = 0
    odom_timeouts: int = 0
    clock_jumps: int = 0
    nonfinite_commands: int = 0
    odom_implausible: int = 0
    #: control steps whose commands were saturated (vessel.max_thrust_u / max_thrust_r)
    thrust_saturated: int = 0
    #: leg switches of a route, and mu for another leg than the active one (dropped)
    leg_switches: int = 0
    mu_wrong_leg: int = 0
    route_finished: bool = False
    saturating: bool = False
    mu_stale: bool = False
    odom_stale: bool = True
    mu_applied: float = 0.0
    mu_commanded: float = 0.0
    events: list[str] = field(default_factory=list)

    def take_events(self) -> list[str]:
        """What happened since the last call (for the node's log): transitions, clock jumps."""
        out, self.events = self.events, []
        return out


class GuidanceController:
    """LOS guidance with the MPC's Delta and the feedback-linearising autopilot, per step.

    Args:
        model: the autopilot's (nominal) vessel model.
        guidance: u_d and the gains of (4)-(5).
        stability: Theorem 1's set; None runs a constant Delta = ``delta0`` (mu ignored; the
            paper's constant-Delta comparison, which may lie outside the set).
        path: the straight path (NED), or a :class:`~.route.Route` (legs, switching rule,
            end of route; module docstring).
        delta0: Delta(0), m (in [Delta1, Delta2] unless ``stability`` is None).
        settings: timing.
        plausibility: the physical plausibility gate on odometry (:mod:`.plausibility`);
            None accepts every finite odometry.
    """

    def __init__(self, model: VesselModel, guidance: GuidanceParams,
                 stability: StabilitySet | None, path: StraightPath | Route, delta0: float,
                 settings: ControllerSettings,
                 plausibility: PlausibilityParams | None = PlausibilityParams()) -> None:
        if not (math.isfinite(delta0) and delta0 > 0.0):
            raise ParameterError(f'delta0 = {delta0!r} must be > 0 (LOS needs Delta > 0)')
        self.autopilot = Autopilot(model, guidance)
        self.tracker: RouteTracker | None = None
        self._new_leg = False
        self.path: StraightPath = self._set_path(path)
        self._y_int = 0.0
        self._y_int_dot = 0.0
        self.settings = settings
        self.stability = stability
        self._integ = (DeltaIntegrator(stability, delta0, clamp=settings.clamp_per_step)
                       if stability is not None else None)
        self._delta_fixed = float(delta0)
        self._odom: tuple[NedState, float] | None = None
        self._mu: tuple[float, float] | None = None
        self._t_last: float | None = None
        self._t_start: float | None = None
        self.gate = OdometryGate(plausibility) if plausibility is not None else None
        self.status = ControllerStatus()

    # --- configuration ---------------------------------------------------------------------
    def _set_path(self, path: StraightPath | Route) -> StraightPath:
        """Follow ``path``: a straight line, or a route (a new tracker from leg 0 unless it is
        the route followed already; the next :meth:`advance` reports it as a switch)."""
        if isinstance(path, Route):
            if self.tracker is None or self.tracker.route != path:
                self.tracker = RouteTracker(path)
                self._new_leg = True
            return self.tracker.path
        self.tracker = None
        return path

    def set_route(self, route: StraightPath | Route) -> None:
        """Follow a new route (or line) from the next step on (e.g. a ``nav_msgs/Path`` on
        ``guidance/route``, converted by :meth:`Route.from_enu_points`, which raises for a bad
        one before anything changes). A route starts at its first leg; Delta is kept."""
        self.path = self._set_path(route)

    @property
    def leg(self) -> int:
        """The active leg (0 on a single path)."""
        return self.tracker.leg if self.tracker is not None else 0

    @property
    def y_int(self) -> float:
        """The ILOS integral state now, s (0 in LOS mode)."""
        return self._y_int

    def reconfigure(self, model: VesselModel, guidance: GuidanceParams,
                    stability: StabilitySet | None, path: StraightPath | Route,
                    settings: ControllerSettings,
                    plausibility: PlausibilityParams | None = None) -> None:
        """Apply new parameters at the next step; Delta, counters and inputs are kept
        (``plausibility`` None keeps the gate as it is; the jump reference is kept; the same
        route keeps its active leg, another one starts at its first leg).

        Raises:
            ParameterError: the current Delta lies outside the new [Delta1, Delta2].
        """
        if stability is not None and self._integ is not None and \
                not stability.delta_in_bounds(self._integ.delta, 0.0):
            p = stability.params
            raise ParameterError(
                f'the current Delta = {self._integ.delta:.4f} m would lie outside the new '
                f'[stability.delta1, stability.delta2] = [{p.delta1}, {p.delta2}] (11)')
        self.autopilot = Autopilot(model, guidance)
        self.path = self._set_path(path)
        self.settings = settings
        if stability is not None and self._integ is not None:
            old = self._integ
            self._integ = DeltaIntegrator(stability, old.delta, clamp=settings.clamp_per_step)
            self._integ.steps, self._integ.violations = old.steps, old.violations
        self.stability = stability
        if plausibility is not None:
            if self.gate is None:
                self.gate = OdometryGate(plausibility)
            else:
                self.gate.params = plausibility

    # --- state -------------------------------------------------------------------------------
    @property
    def delta(self) -> float:
        """Delta now, m."""
        return self._integ.delta if self._integ is not None else self._delta_fixed

    @property
    def steps(self) -> int:
        """Steps at which mu was chosen (the per-step check of (11)-(12))."""
        return self._integ.steps if self._integ is not None else 0

    @property
    def violations_at_steps(self) -> int:
        """Steps whose applied mu left the admissible interval (paper-faithful mode only)."""
        return self._integ.violations if self._integ is not None else 0

    @property
    def odometry(self) -> tuple[NedState, float] | None:
        """The newest usable odometry and its stamp."""
        return self._odom

    # --- inputs ------------------------------------------------------------------------------
    def on_odometry(self, state: NedState, stamp: float) -> None:
        """A well-formed odometry stamped ``stamp`` s; used once it passes the plausibility
        gate (position, speed, jump bounds, :mod:`.plausibility`).

        Raises:
            InputError: a field or the stamp is not finite, or the odometry is implausible
                (the message names the rule; counted in ``status.odom_implausible``). Nothing
                changes: the previous odometry stays in use until it times out.
        """
        vals = (state.x, state.y, state.psi, state.u, state.v, state.r, stamp)
        if not all(math.isfinite(v) for v in vals):
            raise InputError(f'odometry has a non-finite field or stamp: {vals}')
        if self.gate is not None:
            try:
                self.gate.check(state, stamp)
            except InputError:
                self.status.odom_implausible += 1
                raise
        self._odom = (state, stamp)

    def on_mu(self, mu: float, t: float, leg: int | None = None) -> None:
        """The planner's mu, received (or stamped, in lockstep) at ``t`` s; ``leg``: the route
        leg it was computed for (None: the active one). A mu for another leg than the active
        one (computed before a switch) is dropped and counted in ``mu_wrong_leg``.

        Raises:
            InputError: ``mu`` is not finite (counted in ``mu_dropped``; nothing changes).
        """
        if not math.isfinite(mu):
            self.status.mu_dropped += 1
            raise InputError(f'non-finite mu ({mu})')
        if leg is not None and leg != self.leg:
            self.status.mu_wrong_leg += 1
            return
        self._mu = (float(mu), t)

    def mu_due(self, stamp: float) -> bool:
        """Lockstep: True if ``stamp`` is a planner instant whose mu has not arrived yet."""
        period = self.settings.mu_period
        if period is None or self.stability is None:
            return False
        n = stamp / period
        if not math.isfinite(n) or abs(n - round(n)) > 1e-6:
            return False
        return self._mu is None or abs(self._mu[1] - stamp) > 1e-6

    # --- the step ----------------------------------------------------------------------------
    def advance(self, now: float) -> GuidanceSnapshot | None:
        """Move Delta to ``now`` (s); None if time did not advance (nothing to do at ``now``).

        A clock that went back (a restarted ``/clock`` source) starts a new time base: the
        odometry and mu received on the old one are forgotten, Delta is kept.

        Raises:
            InputError: ``now`` is not finite (nothing changes).
        """
        if not math.isfinite(now):
            raise InputError(f'the control instant now = {now!r} s must be finite')
        st = self.status
        if self._t_last is not None:
            dt = now - self._t_last
            if dt < 0.0:
                st.clock_jumps += 1
                st.events.append(f'the clock jumped back by {-dt:.3f} s: forgetting odometry '
                                 'and mu')
                self._odom = None
                self._mu = None
                if self.gate is not None:
                    self.gate.forget()
                self._t_last = self._t_start = now
                st.mu_applied = 0.0
                return None
            if dt == 0.0:
                return None
            dt = min(dt, self.settings.max_catch_up * self.settings.period)
            if self._integ is not None:
                self._integ.advance(dt, st.mu_applied)
                self._keep_in_box()
            if self._y_int_dot != 0.0:
                self._y_int += dt * self._y_int_dot  # the ILOS integral, as Delta (22b)
        else:
            self._t_start = now
        self._t_last = now
        y = math.nan
        switched = False
        if self._odom is not None:
            if self.tracker is not None:
                switched = self._follow_route(now, self._odom[0])
            y = self.path.errors(self._odom[0].x, self._odom[0].y)[1]
        return GuidanceSnapshot(now, self.delta, st.mu_applied, y, self.leg, switched,
                                self._y_int)

    def _follow_route(self, now: float, state: NedState) -> bool:
        """The switching rule at the odometry in use; True if a leg became active now."""
        assert self.tracker is not None
        st = self.status
        upd = self.tracker.update(state.x, state.y)
        if upd.just_finished:
            st.route_finished = True
            policy = self.tracker.route.params.end_of_route
            st.events.append(f'end of the route at leg {upd.leg} (t = {now:.3f} s): '
                             + ('zero thrust commands (end_of_route: stop)' if policy == 'stop'
                                else 'holding the last leg\'s course (end_of_route: '
                                'hold_course)'))
        if not (upd.switched or self._new_leg):
            return False
        self._new_leg = False
        if upd.switched:
            st.leg_switches += 1
            st.events.append(f'leg {upd.leg} active (t = {now:.3f} s, cross-track '
                             f'{upd.cross_track:.3f} m): mu = 0 until the planner\'s mu for it')
        self.path = upd.path
        # the old leg's mu was chosen for another y: 0 is admissible at any y (Theorem 1)
        self._mu = (0.0, now)
        self._y_int = self._y_int_dot = 0.0  # the ILOS integral belongs to a leg
        return True

    def _keep_in_box(self) -> None:
        assert self._integ is not None and self.stability is not None
        p = self.stability.params
        d = self._integ.delta
        if d < p.delta1 or d > p.delta2:
            self._integ.delta = min(max(d, p.delta1), p.delta2)
            self.status.delta_clamped += 1

    def control(self, now: float) -> ControlOutput:
        """The commands at ``now`` (after :meth:`advance`)."""
        st = self.status
        s = self.settings
        st.ticks += 1
        odom = self._odom
        delta = self.delta
        if odom is None or now - odom[1] > s.odom_timeout:
            if not st.odom_stale:
                st.odom_timeouts += 1
                st.events.append(f'no good odometry for more than odom_timeout = '
                                 f'{s.odom_timeout} s: zero commands, Delta held')
            st.odom_stale = True
            st.mu_applied = 0.0
            self._y_int_dot = 0.0
            return ControlOutput(now, 0.0, 0.0, delta, 0.0, 0.0, math.nan, False, math.nan,
                                 leg=self.leg, y_int=self._y_int)
        if st.odom_stale and st.ticks > 1:
            st.events.append('odometry is arriving again')
        st.odom_stale = False
        state, stamp = odom
        _, y = self.path.errors(state.x, state.y)
        if self.tracker is not None and self.tracker.finished and \
                self.tracker.route.params.end_of_route == 'stop':
            st.mu_commanded = st.mu_applied = self._y_int_dot = 0.0
            st.saturating = False
            return ControlOutput(now, 0.0, 0.0, delta, 0.0, 0.0, y, False, stamp,
                                 leg=self.leg, stopped=True, y_int=self._y_int)
        psi_rel = self.path.relative_heading(state.psi)
        mu_cmd = self._current_mu(now) if self._integ is not None else 0.0
        try:
            if self._integ is not None:
                e = los_error(y, self._y_int, self.autopilot.params)  # y in LOS mode
                mu = self._integ.choose(mu_cmd, e, s.period)
                if abs(mu - mu_cmd) > 1e-12:
                    st.clamped_steps += 1
            else:
                mu = 0.0
            out = self.autopilot.compute(y, psi_rel, state.u, state.v, state.r, delta, mu,
                                         self.path.course, self._y_int)
        except InputError as err:
            # a state the control law cannot represent (values whose squares overflow, ...):
            # zero commands and Delta held, as without odometry; the run goes on
            st.nonfinite_commands += 1
            st.events.append(f'the control law cannot use this state ({err}): zero commands, '
                             'Delta held')
            st.mu_commanded, st.mu_applied = mu_cmd, 0.0
            self._y_int_dot = 0.0
            return ControlOutput(now, 0.0, 0.0, delta, 0.0, mu_cmd,
                                 y if math.isfinite(y) else math.nan, False, stamp,
                                 leg=self.leg, y_int=self._y_int)
        st.mu_commanded, st.mu_applied = mu_cmd, mu
        self._y_int_dot = out.y_int_dot
        t_u, t_r = self.autopilot.model.params.saturate(out.thrust_u, out.thrust_r)
        sat = (t_u, t_r) != (out.thrust_u, out.thrust_r)
        if sat:
            st.thrust_saturated += 1
            if not st.saturating:
                st.events.append(f'actuator limits bite: (T_u, T_r) = ({out.thrust_u:.4g} N, '
                                 f'{out.thrust_r:.4g} N m) saturated to ({t_u:.4g}, {t_r:.4g})')
        elif st.saturating:
            st.events.append('actuator limits no longer bite')
        st.saturating = sat
        return ControlOutput(now, t_u, t_r, delta, mu, mu_cmd, y, True, stamp, sat, self.leg,
                             y_int=self._y_int, psi_d=out.psi_d, psi_d_dot=out.psi_d_dot)

    def step(self, now: float) -> ControlOutput | None:
        """:meth:`advance` and :meth:`control` at ``now`` (None if time did not advance)."""
        if self.advance(now) is None:
            return None
        return self.control(now)

    def _current_mu(self, now: float) -> float:
        st = self.status
        ref = self._mu[1] if self._mu is not None else self._t_start
        assert ref is not None
        if now - ref > self.settings.mu_timeout:
            if not st.mu_stale:
                st.mu_timeouts += 1
                st.events.append(f'no mu for more than mu_timeout = {self.settings.mu_timeout} '
                                 's: using mu = 0 (Delta held, stable by Theorem 1)')
            st.mu_stale = True
            return 0.0
        if st.mu_stale and self._mu is not None:
            st.events.append('mu is arriving again')
        st.mu_stale = False
        return self._mu[0] if self._mu is not None else 0.0
