"""The control laws of the closed loop, written once over an ``ops`` namespace.

Every straight-line formula of the loop lives here as a pure function of its inputs, its
coefficients and ``ops``: :data:`FLOAT` (Python floats and ``math``: the reference objects the
nodes wrap call these with it) or :data:`SX` (CasADi: the compiled engine composes the same
functions into one symbolic control step). ``ops`` gives the few operations that differ
between the two (``sin``, ``cos``, ``atan2``, ``hypot``, ``sqrt``, ``fabs``, ``fmin``,
``fmax``, ``where``, ``floor_mod``) and ``check(ok, message)``: with floats a failed check
raises :class:`~los_mpc_guidance.errors.InputError` with the message; symbolically it does
nothing (the compiled engine checks its results for finiteness instead).

The float path keeps the reference objects' operation order exactly (``fmax = max``,
``where(c, a, b) = a if c else b``, ``floor_mod = %``), so the reference loop's floats are
what they were; the symbolic path evaluates the same operations in CasADi (its ``atan2``,
``hypot`` and ``fmod`` against ``math``'s: equal to rounding).

The laws:

- :func:`body_to_ned` (1): the velocity of the vessel in the Earth frame; its second
  component is ``y_dot`` of (1b).
- :func:`path_errors`, :func:`wrap`: the along- and cross-track errors of a straight line and
  the relative heading.
- :func:`los` (6) and :func:`ilos_errors` (integral LOS): the heading reference and its
  derivatives.
- :func:`roots` (7)-(8) and :func:`admissible_interval` (11)-(12): Theorem 1's set.
- :func:`autopilot` (4)-(5) with :func:`saturate`, the actuator limits.
- :func:`surge_force`, :func:`yaw_force`, :func:`sway_coefficients`, :func:`nu_dot`,
  :func:`plant_rhs` (1)-(3): the vessel model.

Coefficients are frozen dataclasses of numbers (:class:`VesselCoeffs`, :class:`GuidanceCoeffs`,
:class:`StabilityCoeffs`, :class:`PathCoeffs`) that hold floats or CasADi symbols alike
(:meth:`Coeffs.vector` and :meth:`Coeffs.from_vector`).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass
from typing import Any, Callable, Sequence, TypeVar

from ..errors import InputError

FLOAT_MAX = sys.float_info.max
TWO_PI = 2.0 * math.pi

T = TypeVar('T', bound='Coeffs')


# --- the two namespaces -----------------------------------------------------------------------
def _float_where(cond: Any, a: Any, b: Any) -> Any:
    return a if cond else b


def _float_check(ok: Callable[[], bool], message: Callable[[], str]) -> None:
    if not ok():
        raise InputError(message())


def _float_mod(a: float, m: float) -> float:
    return a % m


class Ops:
    """The operations a law may use besides arithmetic (see the module docstring)."""

    def __init__(self, name: str, **fns: Callable[..., Any]) -> None:
        self.name = name
        for k, f in fns.items():
            setattr(self, k, f)

    def __repr__(self) -> str:
        return f'<ops {self.name}>'


#: floats: ``math`` and Python's ``min``/``max``, ``%``, ``x if c else y``; checks raise
FLOAT = Ops('float', sin=math.sin, cos=math.cos, atan2=math.atan2, hypot=math.hypot,
            sqrt=math.sqrt, fabs=abs, fmin=min, fmax=max, where=_float_where,
            floor_mod=_float_mod, check=_float_check, symbolic=False)


def _sx_ops() -> Ops:
    import casadi as ca

    def floor_mod(a: Any, m: float) -> Any:  # Python's %: fmod, then + m where negative
        r = ca.fmod(a, m)
        return ca.if_else(r < 0.0, r + m, r)

    def check(ok: Callable[[], bool], message: Callable[[], str]) -> None:
        return None

    return Ops('casadi', sin=ca.sin, cos=ca.cos, atan2=ca.atan2, hypot=ca.hypot, sqrt=ca.sqrt,
               fabs=ca.fabs, fmin=ca.fmin, fmax=ca.fmax, where=ca.if_else,
               floor_mod=floor_mod, check=check, symbolic=True)


class _LazySx:
    """:data:`SX`, built on first use (CasADi is imported only by who needs it)."""

    _ops: Ops | None = None

    def __getattr__(self, name: str) -> Any:
        if _LazySx._ops is None:
            _LazySx._ops = _sx_ops()
        return getattr(_LazySx._ops, name)


#: CasADi: ``casadi.sin`` ..., ``if_else``, ``fmod``; checks do nothing
SX: Any = _LazySx()


# --- coefficients -----------------------------------------------------------------------------
class Coeffs:
    """A frozen dataclass of numbers (floats or CasADi symbols), flattened in field order."""

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))  # type: ignore[arg-type]

    def vector(self) -> list[Any]:
        return [getattr(self, n) for n in self.names()]

    @classmethod
    def from_vector(cls: type[T], v: Sequence[Any]) -> T:
        return cls(*(v[i] for i in range(len(cls.names()))))


@dataclass(frozen=True)
class VesselCoeffs(Coeffs):
    """The shifted-frame model (3) of one vessel (:class:`~.model.VesselModel`).

    ``F_u = fu_a v r + fu_b r^2 + fu_c u`` (3a), ``F_r = fr_uv u v + fr_ur u r + fr_v v +
    fr_r r`` (3c), ``X(u) = x1 u + x0``, ``Y(u) = y1 u + y0`` (3b); ``gi`` maps the
    accelerations ``[tau_u, tau_r]`` to the inputs ``[T_u, T_r]``; ``lim_u`` (N), ``lim_r``
    (N m) are the actuator limits; ``mp``, ``dp``, ``bp``, ``mi`` are M_P, D_P, B_P and
    M_P^-1 of (2), row by row.
    """

    fu_a: Any
    fu_b: Any
    fu_c: Any
    fr_uv: Any
    fr_ur: Any
    fr_v: Any
    fr_r: Any
    x1: Any
    x0: Any
    y1: Any
    y0: Any
    gi00: Any
    gi01: Any
    gi10: Any
    gi11: Any
    lim_u: Any
    lim_r: Any
    mp00: Any
    mp01: Any
    mp02: Any
    mp10: Any
    mp11: Any
    mp12: Any
    mp20: Any
    mp21: Any
    mp22: Any
    dp00: Any
    dp01: Any
    dp02: Any
    dp10: Any
    dp11: Any
    dp12: Any
    dp20: Any
    dp21: Any
    dp22: Any
    bp00: Any
    bp01: Any
    bp10: Any
    bp11: Any
    bp20: Any
    bp21: Any
    mi00: Any
    mi01: Any
    mi02: Any
    mi10: Any
    mi11: Any
    mi12: Any
    mi20: Any
    mi21: Any
    mi22: Any


@dataclass(frozen=True)
class GuidanceCoeffs(Coeffs):
    """u_d (m/s) and the gains of (4)-(5) (1/s, 1/s^2, 1/s); ``sigma``: the ILOS gain (m/s)."""

    u_d: Any
    k_u: Any
    k_psi: Any
    k_r: Any
    sigma: Any


@dataclass(frozen=True)
class StabilityCoeffs(Coeffs):
    """Theorem 1: ``X_d``, ``Y_d`` (1/s), u_d (m/s), alpha, Delta_bar (m/s), Delta1, Delta2 (m)."""

    x_d: Any
    y_d: Any
    u_d: Any
    alpha: Any
    delta_bar: Any
    delta1: Any
    delta2: Any


@dataclass(frozen=True)
class PathCoeffs(Coeffs):
    """A straight line: a point (NED, m), its course chi_p (rad) and ``cos``, ``sin`` of it."""

    x0: Any
    y0: Any
    course: Any
    cos: Any
    sin: Any


# --- kinematics and path ----------------------------------------------------------------------
def body_to_ned(u: Any, v: Any, c: Any, s: Any) -> tuple[Any, Any]:
    """``(x_dot, y_dot) = (u cos psi - v sin psi, u sin psi + v cos psi)`` (1), with
    ``c, s = cos psi, sin psi``; relative to a path's frame the second is the paper's (1b)."""
    return u * c - v * s, u * s + v * c


def wrap(a: Any, ops: Any) -> Any:
    """The smallest signed angle: ``a`` mapped to [-pi, pi) (``(-tiny) % 2 pi`` rounds to
    2 pi, hence the correction)."""
    w = ops.floor_mod(a + math.pi, TWO_PI) - math.pi
    return ops.where(w >= math.pi, w - TWO_PI, w)


def path_errors(x: Any, y: Any, path: PathCoeffs) -> tuple[Any, Any]:
    """``(along_track, cross_track)`` of the point (x, y) to the line, m: ``cross_track =
    -(x - x0) sin chi_p + (y - y0) cos chi_p`` is the paper's y."""
    dx, dy = x - path.x0, y - path.y0
    c, s = path.cos, path.sin
    return dx * c + dy * s, -dx * s + dy * c


def enu_heading(a: Any, ops: Any) -> Any:
    """``pi/2 - a`` wrapped: a NED heading of an ENU yaw and back (an involution)."""
    return wrap(0.5 * math.pi - a, ops)


def yaw_quaternion(yaw: Any, ops: Any) -> tuple[Any, Any, Any, Any]:
    """``(x, y, z, w)`` of a rotation by ``yaw`` (rad) about +z."""
    return 0.0, 0.0, ops.sin(0.5 * yaw), ops.cos(0.5 * yaw)


def quaternion_yaw(qx: Any, qy: Any, qz: Any, qw: Any, ops: Any) -> Any:
    """The yaw of a unit quaternion, ``atan2(2 (w z + x y), 1 - 2 (y^2 + z^2))`` (ZYX)."""
    return ops.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def wire_heading(psi: Any, ops: Any) -> Any:
    """The NED heading psi as a node receives it after the wire's ENU yaw quaternion."""
    return enu_heading(quaternion_yaw(*yaw_quaternion(enu_heading(psi, ops), ops), ops), ops)


# --- LOS (6) and integral LOS -----------------------------------------------------------------
def los(y: Any, delta: Any, y_dot: Any, mu: Any, y_ddot: Any, mu_dot: Any,
        ops: Any) -> tuple[Any, Any, Any]:
    """``(psi_d, psi_d_dot, psi_d_ddot)`` of LOS (6), ``psi_d = -atan(y / Delta)``, with
    ``Delta_dot = mu``: ``psi_d_dot = -(Delta y_dot - y mu) / (Delta^2 + y^2)`` and its
    derivative, evaluated scaled by ``s = max(|y|, Delta)`` (``Delta^2 + y^2`` is never
    formed; see :func:`~.guidance.los_reference`). The float path checks that the rates are
    finite."""
    s = ops.fmax(ops.fabs(y), delta)
    yh, dh = y / s, delta / s
    sd = s * (dh * dh + yh * yh)
    rate = (dh * y_dot - yh * mu) / sd  # (Delta y_dot - y mu) / (Delta^2 + y^2)
    drate = 2.0 * (dh * mu + yh * y_dot) / sd  # d_dot / d
    psi_d_dot = -rate
    psi_d_ddot = -(dh * y_ddot - yh * mu_dot) / sd + rate * drate
    ops.check(lambda: math.isfinite(psi_d_dot) and math.isfinite(psi_d_ddot),
              lambda: f'the LOS rates (6) at y = {y!r}, Delta = {delta!r}, y_dot = {y_dot!r}, '
                      f'mu = {mu!r}, y_ddot = {y_ddot!r} lie beyond the float range')
    return -ops.atan2(y, delta), psi_d_dot, psi_d_ddot


def los_error(y: Any, y_int: Any, sigma: Any) -> Any:
    """The error integral LOS acts on, ``e = y + sigma y_int`` (m)."""
    return y + sigma * y_int


def ilos_errors(y: Any, y_int: Any, delta: Any, y_dot: Any, mu: Any, y_ddot: Any,
                sigma: Any, ops: Any) -> tuple[Any, Any, Any, Any]:
    """``(e, y_int_dot, e_dot, e_ddot)`` of integral LOS (:func:`~.guidance.ilos_reference`):
    the error ``e = y + sigma y_int`` the LOS angle acts on, the anti-windup rate
    ``y_int_dot = Delta y / (e^2 + Delta^2)`` and e's derivatives (scaled by
    ``s = max(|e|, Delta)``); the heading is :func:`los` at ``(e, Delta, e_dot, mu, e_ddot)``."""
    e = los_error(y, y_int, sigma)
    s = ops.fmax(ops.fabs(e), delta)
    eh, dh, yh = e / s, delta / s, y / s
    d = eh * eh + dh * dh  # g / s^2, in [1, 2]
    y_int_dot = dh * yh / d
    e_dot = y_dot + sigma * y_int_dot
    y_int_ddot = ((mu * yh + dh * y_dot) / (s * d)
                  - 2.0 * dh * yh * (eh * e_dot + dh * mu) / (s * d * d))
    e_ddot = y_ddot + sigma * y_int_ddot
    ops.check(lambda: all(math.isfinite(v) for v in (e, y_int_dot, e_dot, e_ddot)),
              lambda: f'the ILOS rates at (y, y_int, Delta, y_dot, mu, y_ddot, sigma) = '
                      f'{(y, y_int, delta, y_dot, mu, y_ddot, sigma)} lie beyond the float '
                      'range')
    return e, y_int_dot, e_dot, e_ddot


def ilos(y: Any, y_int: Any, delta: Any, y_dot: Any, mu: Any, y_ddot: Any, sigma: Any,
         ops: Any) -> tuple[Any, Any, Any, Any]:
    """``(psi_d, psi_d_dot, psi_d_ddot, y_int_dot)`` of integral LOS: :func:`los` at the
    error and rates of :func:`ilos_errors`."""
    e, y_int_dot, e_dot, e_ddot = ilos_errors(y, y_int, delta, y_dot, mu, y_ddot, sigma, ops)
    return (*los(e, delta, e_dot, mu, e_ddot, 0.0, ops), y_int_dot)


# --- Theorem 1 (7)-(12) -----------------------------------------------------------------------
def roots(y: Any, delta: Any, c: StabilityCoeffs, ops: Any) -> tuple[Any, Any]:
    """``(lambda1, lambda2)``, the roots of q (7) with kappa (8), evaluated scaled by
    ``p = hypot(Delta, y)`` (see :meth:`~.stability.StabilitySet._roots` for the forms).

    The large root may come out as -inf / +inf beyond the float range. The float path checks
    that p is finite, that the discriminant and ``(kappa X_d)^2`` can be formed and that the
    roots are not degenerate (an :class:`InputError` each); the caller has checked that y,
    Delta are finite and Delta > 2 X_d / Y_d.
    """
    xd, yd, ud = c.x_d, c.y_d, c.u_d
    p = ops.hypot(delta, y)
    ops.check(lambda: math.isfinite(p),
              lambda: f'p = sqrt(Delta^2 + y^2) at y = {y!r}, Delta = {delta!r} lies beyond '
                      'the float range: the state cannot be represented')
    t = delta / p
    k = delta * delta * (2.0 * delta * yd - 3.0 * xd) / (xd * xd * ud)  # (8)
    kp = 6.0 * delta * (delta * yd - xd) / (xd * xd * ud)
    kx = k * xd
    a2 = delta - kx * ud * (t / p)
    big_a = kx * kx
    b = -2.0 * ud * kp + 2.0 * a2 * (kx / p) / p
    cc = 4.0 * ud * k * (yd - xd * t * (t / p)) - a2 * (a2 / p)
    disc = b * b + 4.0 * (big_a / p / p) * (cc / p)
    ops.check(lambda: (disc >= 0.0 and math.isfinite(disc) and big_a > 0.0
                       and math.isfinite(big_a)),
              lambda: f'q (7) at y = {y!r} m, Delta = {delta!r} m cannot be evaluated in '
                      f'floating point (discriminant {disc!r}, (kappa X_d)^2 = {big_a!r})')
    s = ops.sqrt(disc)

    def negative_b() -> tuple[Any, Any]:
        den = s - b
        ops.check(lambda: den > 0.0,
                  lambda: f'q (7) at y = {y!r} m, Delta = {delta!r} m: degenerate roots')
        f = den / (2.0 * big_a)
        return -(((f * p) * p) * p), 2.0 * cc / den

    def positive_b() -> tuple[Any, Any]:
        den = b + s
        f = den / (2.0 * big_a)
        return -2.0 * cc / den, ((f * p) * p) * p

    if not ops.symbolic:
        return negative_b() if b <= 0.0 else positive_b()
    neg, pos = negative_b(), positive_b()
    return ops.where(b <= 0.0, neg[0], pos[0]), ops.where(b <= 0.0, neg[1], pos[1])


def clip_float(x: Any, ops: Any) -> Any:
    """``x`` limited to the float range (a quotient by a subnormal ``dt`` may overflow)."""
    return ops.fmin(ops.fmax(x, -FLOAT_MAX), FLOAT_MAX)


def admissible_interval(l1: Any, l2: Any, delta: Any, dt: Any, c: StabilityCoeffs,
                        ops: Any) -> tuple[Any, Any, Any, Any]:
    """``(low, high, lambda1, lambda2)``: the mu that (11)-(12) admit at Delta given the roots
    ``l1, l2`` there (:func:`roots`): ``[alpha lambda1, alpha lambda2] ∩ [-Delta_bar,
    Delta_bar]`` and, so that Delta stays in [Delta1, Delta2] (11), ``Delta + dt mu`` in the box
    (``dt`` s) or, with ``dt`` None, mu >= 0 at Delta <= Delta1 and mu <= 0 at Delta >= Delta2.
    Roots beyond the float range are reported as ``-/+ FLOAT_MAX``."""
    l1 = ops.fmax(l1, -FLOAT_MAX)
    l2 = ops.fmin(l2, FLOAT_MAX)
    low = ops.fmax(c.alpha * l1, -c.delta_bar)
    high = ops.fmin(c.alpha * l2, c.delta_bar)
    if dt is not None:
        low = ops.fmax(low, clip_float((c.delta1 - delta) / dt, ops))
        high = ops.fmin(high, clip_float((c.delta2 - delta) / dt, ops))
    else:
        low = ops.where(delta <= c.delta1, ops.fmax(low, 0.0), low)
        high = ops.where(delta >= c.delta2, ops.fmin(high, 0.0), high)
    return low, high, l1, l2


def delta_step(delta: Any, dt: Any, mu: Any) -> Any:
    """The lookahead ``dt`` s on: ``Delta + dt mu``, m (22b, an Euler step of Delta' = mu)."""
    return delta + dt * mu


def choose_mu(mu_cmd: Any, low: Any, high: Any, delta_bar: Any, clamp: bool,
              ops: Any) -> Any:
    """The mu applied over the next step: ``mu_cmd`` clamped to [low, high] (``clamp``) or as
    commanded (paper-faithful), and within ``|mu| <= Delta_bar`` (12) in both modes."""
    mu = ops.fmin(ops.fmax(mu_cmd, low), high) if clamp else mu_cmd
    return ops.fmin(ops.fmax(mu, -delta_bar), delta_bar)


# --- the autopilot (4)-(5) ----------------------------------------------------------------------
def surge_force(v: VesselCoeffs, u: Any, sv: Any, r: Any) -> Any:
    """F_u(u, v, r) of (3a), m/s^2 (``sv`` is the sway speed v)."""
    return v.fu_a * sv * r + v.fu_b * r * r + v.fu_c * u


def yaw_force(v: VesselCoeffs, u: Any, sv: Any, r: Any) -> Any:
    """F_r(u, v, r) of (3c), rad/s^2."""
    return v.fr_uv * u * sv + v.fr_ur * u * r + v.fr_v * sv + v.fr_r * r


def sway_coefficients(v: VesselCoeffs, u: Any) -> tuple[Any, Any]:
    """``(X(u), Y(u))`` of (3b): ``v_dot = Y(u) v + X(u) r``."""
    return v.x1 * u + v.x0, v.y1 * u + v.y0


def thrust_from_tau(v: VesselCoeffs, tau_u: Any, tau_r: Any) -> tuple[Any, Any]:
    """The inputs ``T = [T_u, T_r]`` that make the accelerations ``[tau_u, tau_r]`` of (3)."""
    return v.gi00 * tau_u + v.gi01 * tau_r, v.gi10 * tau_u + v.gi11 * tau_r


def saturate(t_u: Any, t_r: Any, lim_u: Any, lim_r: Any, ops: Any) -> tuple[Any, Any]:
    """``(T_u, T_r)`` limited to ``[-lim_u, lim_u] x [-lim_r, lim_r]`` (the actuator limits)."""
    return ops.fmin(ops.fmax(t_u, -lim_u), lim_u), ops.fmin(ops.fmax(t_r, -lim_r), lim_r)


#: ``reference(y, y_int, Delta, y_dot, mu, y_ddot) -> (psi_d, psi_d_dot, psi_d_ddot,
#: y_int_dot)``: the heading reference the autopilot tracks (LOS or ILOS)
Reference = Callable[[Any, Any, Any, Any, Any, Any], tuple[Any, Any, Any, Any]]


def los_reference_law(ops: Any) -> Reference:
    """:func:`los` (6) as a :data:`Reference` (``y_int`` unused, ``y_int_dot = 0``)."""
    def ref(y: Any, y_int: Any, delta: Any, y_dot: Any, mu: Any, y_ddot: Any) -> Any:
        return (*los(y, delta, y_dot, mu, y_ddot, 0.0, ops), 0.0)
    return ref


def ilos_reference_law(sigma: Any, ops: Any) -> Reference:
    """:func:`ilos` with gain ``sigma`` as a :data:`Reference`."""
    def ref(y: Any, y_int: Any, delta: Any, y_dot: Any, mu: Any, y_ddot: Any) -> Any:
        return ilos(y, y_int, delta, y_dot, mu, y_ddot, sigma, ops)
    return ref


def autopilot(m: VesselCoeffs, g: GuidanceCoeffs, reference: Reference, y: Any, psi_rel: Any,
              u: Any, v: Any, r: Any, delta: Any, mu: Any, course: Any, y_int: Any,
              ops: Any) -> tuple[Any, Any, Any, Any, Any, Any, Any, Any]:
    """The feedback-linearising autopilot (4)-(5) at the path-frame state (y, psi - chi_p, u,
    v, r), lookahead Delta and mu = Delta_dot::

        (4) tau_u = -F_u - k_u (u - u_d)
        (5) tau_r = -F_r + psi_d_ddot - k_psi (psi - psi_d) - k_r (r - psi_d_dot)

    with ``psi_d_ddot`` from y_ddot of (1b), (3a) under (4) and (3b), and the heading
    reference of ``reference`` (LOS (6) or ILOS). Returns ``(tau_u, tau_r, T_u, T_r, psi_d
    (NED, wrapped), psi_d_dot, heading error, y_int_dot)``, before the actuator limits.
    """
    s, c = ops.sin(psi_rel), ops.cos(psi_rel)
    y_dot = body_to_ned(u, v, c, s)[1]  # (1b)
    u_err = u - g.u_d
    tau_u = -surge_force(m, u, v, r) - g.k_u * u_err  # (4)
    u_dot = -g.k_u * u_err  # (3a) with (4)
    x_u, y_u = sway_coefficients(m, u)
    v_dot = y_u * v + x_u * r  # (3b)
    y_ddot = u_dot * s + u * c * r + v_dot * c - v * s * r
    psi_d, psi_d_dot, psi_d_ddot, y_int_dot = reference(y, y_int, delta, y_dot, mu, y_ddot)
    err = wrap(psi_rel - psi_d, ops)
    tau_r = (-yaw_force(m, u, v, r) + psi_d_ddot - g.k_psi * err
             - g.k_r * (r - psi_d_dot))  # (5)
    t_u, t_r = thrust_from_tau(m, tau_u, tau_r)
    return (tau_u, tau_r, t_u, t_r, wrap(psi_d + course, ops), psi_d_dot, err, y_int_dot)


# --- the vessel (1)-(2) -----------------------------------------------------------------------
def nu_dot(m: VesselCoeffs, u: Any, v: Any, r: Any, t_u: Any, t_r: Any
           ) -> tuple[Any, Any, Any]:
    """The full model (2) in the shifted frame, ``M_P^-1 (B_P T - C_P(nu) nu - D_P nu)``,
    scalar arithmetic (C_P skew-symmetric from M_P's entries)."""
    c13 = -m.mp11 * v - m.mp12 * r
    c23 = m.mp00 * u
    # f = B_P T - C_P nu - D_P nu
    f0 = m.bp00 * t_u + m.bp01 * t_r - c13 * r - m.dp00 * u - m.dp01 * v - m.dp02 * r
    f1 = m.bp10 * t_u + m.bp11 * t_r - c23 * r - m.dp10 * u - m.dp11 * v - m.dp12 * r
    f2 = (m.bp20 * t_u + m.bp21 * t_r + c13 * u + c23 * v
          - m.dp20 * u - m.dp21 * v - m.dp22 * r)
    return (m.mi00 * f0 + m.mi01 * f1 + m.mi02 * f2,
            m.mi10 * f0 + m.mi11 * f1 + m.mi12 * f2,
            m.mi20 * f0 + m.mi21 * f1 + m.mi22 * f2)


def plant_rhs(m: VesselCoeffs, xv: Sequence[Any], t_u: Any, t_r: Any,
              current: Sequence[Any] | None, ops: Any) -> list[Any]:
    """Right-hand side of (1)-(2) for ``xv = [x, y, psi, u, v, r]`` and ``T = [T_u, T_r]``,
    with an optional constant current ``[V_N, V_E]`` (m/s) added to eta_dot (None: none)."""
    psi, u, v, r = xv[2], xv[3], xv[4], xv[5]
    x_dot, y_dot = body_to_ned(u, v, ops.cos(psi), ops.sin(psi))  # (1a), (1b)
    if current is not None:
        x_dot += current[0]
        y_dot += current[1]
    return [x_dot, y_dot, r, *nu_dot(m, u, v, r, t_u, t_r)]
