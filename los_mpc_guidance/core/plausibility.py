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
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from ..errors import InputError, ParameterError
from .frames import NedState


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
    - ``max_yaw_rate = 5.0`` rad/s (the paper's run peaks at 0.79 rad/s);
    - ``jump_tolerance = 1.0`` m (measurement noise and stamp jitter on top of the speed rule);
    - ``jump_reset = 5.0`` s (see the module docstring).
    """

    max_position: float = 1.0e5
    max_speed: float = 3.0
    max_yaw_rate: float = 5.0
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
