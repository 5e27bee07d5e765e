"""Physical plausibility of odometry: where a vessel can be, how fast, and how far it can move.

Finite, well-formed odometry (``frames.enu_odometry_to_ned`` checks that) can still be
impossible for the vessel: a position 1e12 m from the odom origin, a speed of 1e155 m/s, a
position that jumped 1 km between two fixes 20 ms apart. Such a fix is a fault of the source
(a foreign publisher, a reset estimator, a corrupted message), and the control law must never
see it: the paper's LOS law (6) and the stability set (7)-(12) are evaluated at the measured
(y, Delta), and values whose squares overflow cannot be represented at all.

:class:`OdometryGate` applies three rules to each fix, in this order, and raises
:class:`~los_mpc_guidance.errors.InputError` naming the rule and the values (the fix is then
dropped and counted, like a NaN):

1. **position**: ``|x|, |y| <= max_position`` (NED, m, in the odom frame);
2. **speed**: ``sqrt(u^2 + v^2) <= max_speed`` (m/s, through the water) and
   ``|r| <= max_yaw_rate`` (rad/s);
3. **jump**: the distance to the last accepted fix is at most
   ``max_speed |t - t_last| + jump_tolerance`` (the vessel cannot move faster than its top
   speed between the two stamps). When the last accepted fix is older than ``jump_reset`` s
   (the source was silent, or every fix since was dropped), there is no reference: the next fix
   that passes rules 1-2 becomes the new one (a relocated odom source is picked up again).
   :meth:`OdometryGate.forget` drops the reference (a new time base).

A fix that is dropped never becomes the reference.

The gate must never drop genuine odometry, so its bounds are checked against the vessel
(:func:`check_vessel`: ``max_speed`` at least the top speed of (2) at full surge thrust,
``max_yaw_rate`` at least :data:`YAW_RATE_MARGIN` times the top yaw rate :func:`top_yaw_rate`
under the actuator limits), and the plant's initial state and current against the gate
(:func:`check_state`, :func:`check_current`); a path's point must lie inside
``max_position`` (:func:`check_point`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError, ParameterError
from .frames import NedState
from .model import VesselModel, VesselParams


@dataclass(frozen=True)
class PlausibilityParams:
    """Bounds on odometry a Cybership II-sized vessel can produce (m, m/s, rad/s, s).

    Defaults, each far outside normal operation and far inside the float range:

    - ``max_position = 1e5`` m: 100 km from the odom origin (a 1.255-m model ship in a basin,
      or any vessel within a day's run of its start; raise it for long missions);
    - ``max_speed = 3.0`` m/s: above the plant model's top speed at full surge thrust
      (``vessel.max_thrust_u / d11 = 2.0 / 0.72 = 2.8`` m/s with the linear damping of (2); a
      real Cybership II is slower). It also bounds the speed over ground between two fixes,
      so it must include any current;
    - ``max_yaw_rate = 15.0`` rad/s: above what the plant model can reach under its actuator
      limits (:func:`check_vessel`: ``YAW_RATE_MARGIN * top_yaw_rate`` = 1.05 x 10.49 =
      11.0 rad/s for the calibrated Cybership II at ``vessel.max_thrust_r = 20`` N m, 12.6 rad/s
      for the published identification); the paper's run peaks at 0.79 rad/s;
    - ``jump_tolerance = 1.0`` m (measurement noise and stamp jitter on top of the speed rule);
    - ``jump_reset = 5.0`` s (see the module docstring).
    """

    max_position: float = 1.0e5
    max_speed: float = 3.0
    max_yaw_rate: float = 15.0
    jump_tolerance: float = 1.0
    jump_reset: float = 5.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and not isinstance(value, bool)
                    and math.isfinite(value) and value > 0.0):
                raise ParameterError(
                    f'plausibility.{f.name} = {value!r} must be a finite number > 0')
        if self.max_position > 1e150:
            raise ParameterError(
                f'plausibility.max_position = {self.max_position!r} must be <= 1e150 m (the '
                'squares of positions must stay representable)')
        if self.max_speed > 1e150:
            raise ParameterError(
                f'plausibility.max_speed = {self.max_speed!r} must be <= 1e150 m/s (the '
                'squares of speeds must stay representable)')
        if self.max_yaw_rate > 1e150:
            raise ParameterError(
                f'plausibility.max_yaw_rate = {self.max_yaw_rate!r} must be <= 1e150 rad/s')


#: ``max_yaw_rate`` must be at least this many times :func:`top_yaw_rate`: the steady state is
#: not the largest yaw rate of a transient. Simulated (RK4, 5 ms) from states inside the default
#: gate with the moment at its limit and the surge force switched at random or at the
#: lightly damped mode's frequency (10.5 rad/s), |r| reached at most 1.021 times the steady
#: state.
YAW_RATE_MARGIN = 1.05


def top_speed(vessel: VesselParams) -> float:
    """The steady surge speed at full thrust, ``max_thrust_u / d11`` (m/s; linear damping
    of (2), no turn)."""
    return vessel.max_thrust_u / vessel.d11


def steady_state(model: VesselModel, t_u: float, t_r: float) -> tuple[float, float, float]:
    """``(u, v, r)`` (m/s, m/s, rad/s) where the full model (2) is at rest under the constant
    inputs ``T = [t_u, t_r]``: Newton's method on ``B_P T - C_P(nu) nu - D_P nu = 0``, continued
    from rest along ``T = s [t_u, t_r]``, ``s`` from 0 to 1 in 40 steps (the turn's Coriolis
    terms move the steady state far from the solution without them).

    Raises:
        ParameterError: it does not converge (the vessel has no steady turn under these
            inputs: its damping does not hold it).
    """
    mp, dp = model.M_P, model.D_P
    m11, m22, m23 = float(mp[0, 0]), float(mp[1, 1]), float(mp[1, 2])
    full = model.B_P @ np.array([t_u, t_r])
    tol = 1e-11 * max(1.0, float(np.max(np.abs(full))))

    def resid(nu: np.ndarray, bt: np.ndarray) -> np.ndarray:
        u, v, r = nu
        cor = np.array([-(m22 * v + m23 * r) * r, m11 * u * r,
                        (m22 - m11) * u * v + m23 * u * r])
        return bt - cor - dp @ nu

    def jac(nu: np.ndarray) -> np.ndarray:
        u, v, r = nu
        jc = np.array([[0.0, -m22 * r, -m22 * v - 2.0 * m23 * r],
                       [m11 * r, 0.0, m11 * u],
                       [(m22 - m11) * v + m23 * r, (m22 - m11) * u, m23 * u]])
        return -jc - dp

    nu = np.zeros(3)
    for s in np.linspace(0.0, 1.0, 41)[1:]:
        bt = s * full
        for _ in range(50):
            f = resid(nu, bt)
            if not np.all(np.isfinite(f)):
                break
            if float(np.max(np.abs(f))) <= tol:
                break
            try:
                nu = nu - np.linalg.solve(jac(nu), f)
            except np.linalg.LinAlgError:
                break
        else:
            continue
        if not (np.all(np.isfinite(f)) and float(np.max(np.abs(f))) <= tol):
            break
    else:
        return float(nu[0]), float(nu[1]), float(nu[2])
    raise ParameterError(
        f'vessel: no steady state of (2) under T_u = {t_u:g} N, T_r = {t_r:g} N m (the '
        'damping does not hold a turn at the actuator limits): the top yaw rate is unknown')


@functools.lru_cache(maxsize=64)  # every parameter change rebuilds the check (40 ms)
def top_yaw_rate(vessel: VesselParams) -> float:
    """The largest steady yaw rate of the model (2) under the actuator limits, rad/s: ``|r|``
    at rest under the full moment ``T_r = max_thrust_r`` with ``T_u`` in ``{-max_thrust_u, 0,
    max_thrust_u}`` (the model is symmetric in ``(v, r, T_r)``, so ``-max_thrust_r`` gives the
    same). 10.49 rad/s for the default Cybership II at 20 N m."""
    model = VesselModel(vessel)
    return max(abs(steady_state(model, t_u, vessel.max_thrust_r)[2])
               for t_u in (-vessel.max_thrust_u, 0.0, vessel.max_thrust_u))


def check_vessel(vessel: VesselParams, params: PlausibilityParams) -> None:
    """The gate lets the vessel's own motion through: ``max_speed >= top_speed(vessel)`` and
    ``max_yaw_rate >= YAW_RATE_MARGIN * top_yaw_rate(vessel)``.

    Raises:
        ParameterError: naming the bound, the vessel's figure and the actuator limit.
    """
    top = top_speed(vessel)
    if params.max_speed < top:
        raise ParameterError(
            f"plausibility.max_speed = {params.max_speed} m/s is below the vessel's top "
            f'speed vessel.max_thrust_u / vessel.d11 = {top:.4g} m/s: odometry of the vessel at '
            'full thrust would be dropped')
    r_top = top_yaw_rate(vessel)
    if params.max_yaw_rate < YAW_RATE_MARGIN * r_top:
        raise ParameterError(
            f'plausibility.max_yaw_rate = {params.max_yaw_rate} rad/s is below '
            f'{YAW_RATE_MARGIN} x the top yaw rate of the vessel under its actuator limits '
            f'(steady state of (2) at vessel.max_thrust_r = {vessel.max_thrust_r} N m: '
            f'{r_top:.4g} rad/s), {YAW_RATE_MARGIN * r_top:.4g} rad/s: odometry of the vessel '
            'turning at full moment would be dropped (raise max_yaw_rate or lower '
            'vessel.max_thrust_r)')


def check_point(prefix: str, x: float, y: float, params: PlausibilityParams) -> None:
    """A position parameter ``(prefix.x, prefix.y)`` (m, either frame: the bound is on each
    coordinate) inside the gate's ``max_position`` (``prefix`` names the two fields, e.g.
    ``'path.x0/y0'`` or ``'initial.x/y'``)."""
    for v in (x, y):
        if not (isinstance(v, (int, float)) and math.isfinite(v)
                and abs(v) <= params.max_position):
            raise ParameterError(
                f'{prefix} = ({x!r}, {y!r}) m must lie within plausibility.max_position = '
                f'{params.max_position:g} m of the odom origin (|x|, |y|; odometry there would '
                'be dropped)')


def check_state(prefix: str, u: float, v: float, r: float, params: PlausibilityParams) -> None:
    """Body velocities ``prefix.u, .v`` (m/s) and ``prefix.r`` (rad/s) the gate accepts:
    ``sqrt(u^2 + v^2) <= max_speed``, ``|r| <= max_yaw_rate``."""
    speed = math.hypot(u, v)
    if not speed <= params.max_speed:
        raise ParameterError(
            f'{prefix}.u, {prefix}.v = ({u!r}, {v!r}) m/s: the speed sqrt(u^2 + v^2) = '
            f'{speed:.6g} m/s must be at most plausibility.max_speed = {params.max_speed:g} m/s '
            '(odometry that fast would be dropped)')
    if not abs(r) <= params.max_yaw_rate:
        raise ParameterError(
            f'{prefix}.r = {r!r} rad/s must be at most plausibility.max_yaw_rate = '
            f'{params.max_yaw_rate:g} rad/s in magnitude (odometry turning that fast would be '
            'dropped)')


def check_current(prefix: str, cx: float, cy: float, vessel: VesselParams,
                  params: PlausibilityParams) -> None:
    """A constant current ``(prefix.x, prefix.y)`` (m/s) whose speed, on top of the vessel's
    top speed, stays within ``max_speed``: the jump rule bounds the speed over ground by
    ``max_speed``, and over ground the vessel at full thrust makes ``top_speed + |current|``."""
    speed = math.hypot(cx, cy)
    room = params.max_speed - top_speed(vessel)
    if not speed <= room:
        raise ParameterError(
            f'{prefix}.x, {prefix}.y = ({cx!r}, {cy!r}) m/s: the current speed {speed:.6g} m/s '
            f'must be at most plausibility.max_speed - vessel.max_thrust_u / vessel.d11 = '
            f'{params.max_speed:g} - {top_speed(vessel):.4g} = {room:.4g} m/s (the speed over '
            'ground of the vessel at full thrust must stay within the gate)')


class OdometryGate:
    """The rules of the module docstring, with the last accepted fix as the jump reference.

    Counters: :attr:`dropped` (all rules), :attr:`by_rule` (per rule name), :attr:`last_reason`.
    """

    RULES = ('position', 'speed', 'yaw_rate', 'jump')

    def __init__(self, params: PlausibilityParams = PlausibilityParams()) -> None:
        self.params = params
        self._ref: tuple[float, float, float] | None = None
        self.dropped = 0
        self.by_rule = {r: 0 for r in self.RULES}
        self.last_reason = ''
        #: fixes accepted without a jump reference (the first one, and after ``jump_reset``)
        self.anchors = 0

    def forget(self) -> None:
        """Drop the jump reference (a new time base: the clock went back)."""
        self._ref = None

    def _drop(self, rule: str, text: str) -> InputError:
        self.dropped += 1
        self.by_rule[rule] += 1
        self.last_reason = f'implausible odometry ({rule}): {text}'
        return InputError(self.last_reason)

    def check(self, state: NedState, stamp: float) -> None:
        """Accept ``state`` stamped ``stamp`` s (it becomes the jump reference) or raise.

        Raises:
            InputError: a field or the stamp is not finite, or a rule fails; the message names
                the rule, the value and the bound. The fix is counted and not kept.
        """
        p = self.params
        vals = (state.x, state.y, state.psi, state.u, state.v, state.r, stamp)
        if not all(math.isfinite(v) for v in vals):
            raise InputError(f'odometry has a non-finite field or stamp: {vals}')
        if abs(state.x) > p.max_position or abs(state.y) > p.max_position:
            raise self._drop('position', f'(x, y) = ({state.x:.6g}, {state.y:.6g}) m is more '
                             f'than plausibility.max_position = {p.max_position:g} m from the '
                             'odom origin')
        if abs(state.u) > p.max_speed or abs(state.v) > p.max_speed or \
                math.hypot(state.u, state.v) > p.max_speed:
            raise self._drop('speed', f'speed sqrt(u^2 + v^2) = '
                             f'{math.hypot(state.u, state.v):.6g} m/s exceeds '
                             f'plausibility.max_speed = {p.max_speed:g} m/s')
        if abs(state.r) > p.max_yaw_rate:
            raise self._drop('yaw_rate', f'|r| = {abs(state.r):.6g} rad/s exceeds '
                             f'plausibility.max_yaw_rate = {p.max_yaw_rate:g} rad/s')
        ref = self._ref
        if ref is not None and abs(stamp - ref[2]) <= p.jump_reset:
            dt = abs(stamp - ref[2])
            dist = math.hypot(state.x - ref[0], state.y - ref[1])
            allowed = p.max_speed * dt + p.jump_tolerance
            if dist > allowed:
                raise self._drop('jump', f'moved {dist:.6g} m in {dt:.6g} s since the last '
                                 f'accepted fix; at most plausibility.max_speed * dt + '
                                 f'jump_tolerance = {allowed:.6g} m')
        else:
            self.anchors += 1
        self._ref = (state.x, state.y, stamp)
