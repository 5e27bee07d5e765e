"""The stability set of Lemma 1 and Theorem 1: kappa (8), q (7), its roots, admissible mu.

With ``X_d = -X(u_d) > 0``, ``Y_d = -Y(u_d) > 0`` (Assumption 1) and ``p = sqrt(Delta^2 + y^2)``::

    kappa(Delta) = Delta^2 (2 Delta Y_d - 3 X_d) / (X_d^2 u_d)                  (8)
    q(lambda) = a0 + a1 lambda - (a2 + a3 lambda)^2                               (7)
    a0 = 4 u_d kappa (p Y_d - X_d Delta^2 / p^2),  a1 = -2 u_d p kappa'(Delta)
    a2 = Delta - kappa X_d u_d Delta / p^2,          a3 = -kappa X_d / p

For ``Delta > 2 X_d / Y_d`` q has real roots ``lambda1 < 0 < lambda2`` and q > 0 between them.
Theorem 1: with ``2 X_d/Y_d < Delta1 < Delta2``, ``Delta_bar > 0``, ``0 < alpha < 1``, any Delta(t)
with ``Delta1 <= Delta <= Delta2`` (11) and ``alpha lambda1 <= Delta_dot <= alpha lambda2``,
``|Delta_dot| <= Delta_bar`` (12) keeps the path-following equilibrium UGAS and ULES.

The coefficient functions use arithmetic only, so the MPC builds CasADi expressions from the
same code; :meth:`StabilitySet.admissible_mu` is plain float math, independent of any solver.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

from ..errors import InputError, ParameterError
from . import laws
from .laws import FLOAT
from .model import VesselModel


@dataclass(frozen=True)
class StabilityParams:
    """Theorem 1's design constants (paper values by default).

    ``delta1, delta2`` (m) bound Delta (11); ``delta_bar`` (m/s) bounds |mu|; ``alpha`` in (0, 1)
    shrinks the interval of (12).
    """

    delta1: float = 3.2
    delta2: float = 10.0
    delta_bar: float = 10.0
    alpha: float = 1.0 - 1e-4


def kappa(delta: Any, x_d: float, y_d: float, u_d: float) -> Any:
    """kappa(Delta) of (8)."""
    return delta * delta * (2.0 * delta * y_d - 3.0 * x_d) / (x_d * x_d * u_d)


def kappa_prime(delta: Any, x_d: float, y_d: float, u_d: float) -> Any:
    """d kappa / d Delta = 6 Delta (Delta Y_d - X_d) / (X_d^2 u_d)."""
    return 6.0 * delta * (delta * y_d - x_d) / (x_d * x_d * u_d)


def q_coefficients(y: Any, delta: Any, x_d: float, y_d: float, u_d: float,
                   sqrt: Callable[[Any], Any] = math.sqrt) -> tuple[Any, Any, Any, Any]:
    """``(a0, a1, a2, a3)`` of (7) at (y, Delta)."""
    p2 = delta * delta + y * y
    p = sqrt(p2)
    k = kappa(delta, x_d, y_d, u_d)
    a0 = 4.0 * u_d * k * (p * y_d - x_d * delta * delta / p2)
    a1 = -2.0 * u_d * p * kappa_prime(delta, x_d, y_d, u_d)
    a2 = delta - k * x_d * u_d * delta / p2
    a3 = -k * x_d / p
    return a0, a1, a2, a3


def q_value(lam: Any, y: Any, delta: Any, x_d: float, y_d: float, u_d: float,
            sqrt: Callable[[Any], Any] = math.sqrt) -> Any:
    """q(lambda) of (7)."""
    a0, a1, a2, a3 = q_coefficients(y, delta, x_d, y_d, u_d, sqrt)
    return a0 + a1 * lam - (a2 + a3 * lam) ** 2


def _py_where(cond: Any, a: Any, b: Any) -> Any:
    return a if cond else b


def lambda_roots(y: Any, delta: Any, x_d: float, y_d: float, u_d: float,
                 sqrt: Callable[[Any], Any] = math.sqrt,
                 where: Callable[[Any, Any, Any], Any] = _py_where) -> tuple[Any, Any]:
    """``(lambda1, lambda2)``, the roots of q (7), ``lambda1 < 0 < lambda2`` where q(0) > 0.

    q = A l^2 + B l + C with ``A = -a3^2 < 0``, ``B = a1 - 2 a2 a3``, ``C = a0 - a2^2`` and the
    discriminant ``B^2 - 4 A C > B^2``. Each root is taken from whichever of the two algebraically
    equal forms has no cancellation (``lambda1 lambda2 = C / A``); ``where(cond, a, b)`` picks
    (``casadi.if_else`` for symbolic use).
    """
    a0, a1, a2, a3 = q_coefficients(y, delta, x_d, y_d, u_d, sqrt)
    qa = -a3 * a3
    qb = a1 - 2.0 * a2 * a3
    qc = a0 - a2 * a2
    s = sqrt(qb * qb - 4.0 * qa * qc)
    neg = qb <= 0.0
    lam1 = where(neg, (-qb + s) / (2.0 * qa), 2.0 * qc / (-qb - s))
    lam2 = where(neg, 2.0 * qc / (-qb + s), (-qb - s) / (2.0 * qa))
    return lam1, lam2


class MuInterval(NamedTuple):
    """The admissible interval of mu = Delta_dot at one state, and where each end comes from."""

    low: float
    high: float
    lambda1: float
    lambda2: float

    def contains(self, mu: float, tol: float = 1e-9) -> bool:
        return self.low - tol <= mu <= self.high + tol

    def clamp(self, mu: float) -> float:
        return min(max(mu, self.low), self.high)


class StabilitySet:
    """Theorem 1's constraint set for one vessel model and desired speed, validated once.

    Raises :class:`ParameterError` naming the rule when Assumption 1 or Theorem 1's conditions
    on the parameters fail.
    """

    def __init__(self, model: VesselModel, u_d: float, params: StabilityParams) -> None:
        self.params = params
        self.u_d = u_d
        x_u, y_u = float(model.X(u_d)), float(model.Y(u_d))
        if not x_u < 0.0:
            raise ParameterError(
                f'Assumption 1 needs X(u_d) < 0; the vessel model gives X({u_d}) = {x_u:.6g}')
        if not y_u < 0.0:
            raise ParameterError(
                f'Assumption 1 needs Y(u_d) < 0; the vessel model gives Y({u_d}) = {y_u:.6g}')
        self.x_d = -x_u
        self.y_d = -y_u
        #: 2 X_d / Y_d: Delta1 must exceed it (Theorem 1)
        self.delta_min = 2.0 * self.x_d / self.y_d
        #: the numbers of (7)-(12) for :mod:`.laws`
        self.coeffs = laws.StabilityCoeffs(self.x_d, self.y_d, u_d, params.alpha,
                                           params.delta_bar, params.delta1, params.delta2)
        p = params
        for name in ('delta1', 'delta2', 'delta_bar', 'alpha'):
            if not math.isfinite(getattr(p, name)):
                raise ParameterError(f'stability.{name} = {getattr(p, name)!r} must be finite')
        if not p.delta1 > self.delta_min:
            raise ParameterError(
                f'stability.delta1 = {p.delta1} breaks Theorem 1: Delta1 must exceed '
                f'2 X_d / Y_d = {self.delta_min:.4f} (X_d = {self.x_d:.4f}, Y_d = {self.y_d:.4f})')
        if not p.delta2 > p.delta1:
            raise ParameterError(
                f'stability.delta2 = {p.delta2} breaks Theorem 1: Delta2 must exceed '
                f'Delta1 = {p.delta1}')
        if not p.delta_bar > 0.0:
            raise ParameterError(
                f'stability.delta_bar = {p.delta_bar} breaks Theorem 1: Delta_bar must be > 0')
        if not 0.0 < p.alpha < 1.0:
            raise ParameterError(
                f'stability.alpha = {p.alpha} breaks Theorem 1: alpha must be in (0, 1)')

    def lambdas(self, y: float, delta: float) -> tuple[float, float]:
        """``(lambda1, lambda2)`` at (y, Delta), for any finite y and Delta > 2 X_d / Y_d.

        Plain float code written out on its own (the same (7)-(8) as :func:`lambda_roots`, which
        the MPC turns into CasADi expressions), so the gate every mu passes does not share
        code with the solver's constraints; a test checks that the two agree. It also runs at
        every control step, so it avoids calls.

        Raises:
            InputError: y or Delta is not finite, Delta <= 2 X_d / Y_d (q has no roots
                lambda1 < 0 < lambda2 there, Lemma 1), or a root lies beyond the float range
                (``|lambda1|`` grows like ``|y|^3``: beyond about ``|y| = 1e100`` m), or q
                cannot be formed (``(kappa X_d)^2`` grows like ``Delta^6``: beyond about
                ``Delta = 1e50`` m).
        """
        l1, l2 = self._roots(y, delta)
        if not (math.isfinite(l1) and math.isfinite(l2)):
            raise InputError(
                f'lambda1, lambda2 of (7) at y = {y!r} m, Delta = {delta!r} m lie beyond the '
                f'float range ({l1}, {l2}): the state cannot be represented')
        return l1, l2

    def _roots(self, y: float, delta: float) -> tuple[float, float]:
        """The roots of q (7), evaluated scaled by ``p = hypot(Delta, y)`` so that no
        intermediate overflows or underflows for any finite y (the original form squares p).

        With ``t = Delta / p``, ``A = (kappa X_d)^2``::

            qa = -A / p^2,   qb = p B,   qc = p C,   sqrt(qb^2 - 4 qa qc) = p S
            B = -2 u_d kappa' + 2 a2 kappa X_d / p^2
            C = 4 u_d kappa (Y_d - X_d t^2 / p) - a2^2 / p,   S = sqrt(B^2 + 4 A C / p^3)

        so the large root is ``-/+ p^3 (S -/+ B) / (2 A)`` and the small one ``2 C / (S -/+ B)``
        (the cancellation-free pair of :func:`lambda_roots`). The large root may come out as
        -inf / +inf when its magnitude exceeds the float range; everything else is finite or
        an :class:`InputError`.
        """
        if not (math.isfinite(y) and math.isfinite(delta)):
            raise InputError(f'the stability set needs finite y and Delta; got y = {y!r}, '
                             f'Delta = {delta!r}')
        if not delta > self.delta_min:
            raise InputError(
                f'Delta = {delta!r} m: q (7) has roots lambda1 < 0 < lambda2 only for Delta > '
                f'2 X_d / Y_d = {self.delta_min:.4f} m (Lemma 1)')
        return laws.roots(y, delta, self.coeffs, FLOAT)

    def admissible_mu(self, y: float, delta: float, dt: float | None = None) -> MuInterval:
        """The interval of mu that (11)-(12) admit at (y, Delta).

        ``[alpha lambda1, alpha lambda2] ∩ [-Delta_bar, Delta_bar]``, and, so that Delta stays in
        [Delta1, Delta2] (11): if ``dt`` is given, ``Delta + dt mu`` in [Delta1, Delta2]; else mu
        >= 0 at Delta <= Delta1 and mu <= 0 at Delta >= Delta2. Contains 0 whenever Delta is in
        [Delta1, Delta2].

        Finite for every finite y and every Delta > 2 X_d / Y_d: a root beyond the float range
        (``|y|`` above about 1e100 m) leaves that end at ``Delta_bar``, and is reported as
        ``-/+ sys.float_info.max`` in the interval's ``lambda1`` / ``lambda2``.

        Raises:
            InputError: y, Delta not finite, Delta <= 2 X_d / Y_d or beyond about 1e50 m
                (see :meth:`lambdas`), or ``dt`` not a finite number > 0.
        """
        if dt is not None and not (math.isfinite(dt) and dt > 0.0):
            raise InputError(f'dt = {dt!r} s must be a finite number > 0')
        return MuInterval(*laws.admissible_interval(*self._roots(y, delta), delta, dt,
                                                    self.coeffs, FLOAT))

    def delta_in_bounds(self, delta: float, tol: float = 1e-9) -> bool:
        return self.params.delta1 - tol <= delta <= self.params.delta2 + tol

    def is_admissible(self, y: float, delta: float, mu: float, tol: float = 1e-9) -> bool:
        """True if (y, Delta, mu) satisfies (11)-(12) (continuous-time form); False for a
        non-finite y or mu."""
        if not (math.isfinite(mu) and math.isfinite(y) and self.delta_in_bounds(delta, tol)):
            return False
        return self.admissible_mu(y, delta).contains(mu, tol)

    def check_mu(self, y: float, delta: float, mu: float, dt: float, tol: float = 1e-9) -> bool:
        """True if mu, held for ``dt`` from (y, Delta), is admissible at this sample: (12) here
        and Delta + dt mu within [Delta1, Delta2] (11). The gate every mu passes before it leaves
        the MPC. False also for a non-finite y or mu (nothing can be verified there).

        Raises:
            InputError: ``dt`` is not a finite number > 0.
        """
        if not (math.isfinite(mu) and math.isfinite(y) and self.delta_in_bounds(delta, tol)):
            return False
        # (11) also in Delta's own units: the tolerance on mu, times a long dt, must not let
        # Delta leave its box
        return (self.admissible_mu(y, delta, dt).contains(mu, tol)
                and self.delta_in_bounds(delta + dt * mu, tol))


class DeltaIntegrator:
    """Integrates Delta_dot = mu between MPC samples, per control step (paper eq. 22b in
    continuous form), and counts violations of (11)-(12).

    ``clamp=True`` (default): mu is clamped to the admissible interval at every step, so Theorem 1
    holds at every step, not only at the samples. ``clamp=False`` is the paper-faithful mode:
    the MPC's mu is held over the sample even where it leaves the interval between samples -
    but never beyond ``|mu| <= Delta_bar`` (12), a box that holds in both modes.
    """

    def __init__(self, stability: StabilitySet, delta0: float, clamp: bool = True) -> None:
        if not stability.delta_in_bounds(delta0, 0.0):
            p = stability.params
            raise ParameterError(
                f'initial Delta = {delta0} must lie in [Delta1, Delta2] = [{p.delta1}, {p.delta2}] (11)')
        self.stability = stability
        self.delta = float(delta0)
        self.clamp = clamp
        self.steps = 0
        self.violations = 0

    def choose(self, mu_cmd: float, y: float, dt: float) -> float:
        """The mu to apply over the next ``dt`` from (y, Delta): ``mu_cmd`` clamped to the
        admissible interval (``clamp``) or as commanded within ``[-Delta_bar, Delta_bar]``
        (paper-faithful); counts the step and whether it violates (11)-(12). Delta does not
        move (see :meth:`advance`).

        Raises:
            InputError: ``mu_cmd`` or y not finite, or ``dt`` not a finite number > 0
                (nothing is counted).
        """
        if not math.isfinite(mu_cmd):
            raise InputError(f'mu = {mu_cmd!r} m/s must be finite')
        bar = self.stability.params.delta_bar
        if self.delta <= self.stability.delta_min:
            # paper-faithful drift (without the controller's box) below the domain of (7):
            # (11) is broken already and no interval exists; only |mu| <= Delta_bar is kept
            if not (math.isfinite(y) and math.isfinite(dt) and dt > 0.0):
                raise InputError(f'y = {y!r} m and dt = {dt!r} s must be finite (dt > 0)')
            self.steps += 1
            self.violations += 1
            return min(max(mu_cmd, -bar), bar)
        interval = self.stability.admissible_mu(y, self.delta, dt)
        # clamped (or not: paper-faithful), and |mu| <= Delta_bar (12) in both modes
        mu = laws.choose_mu(mu_cmd, interval.low, interval.high, bar, self.clamp, FLOAT)
        self.steps += 1
        if not interval.contains(mu):
            self.violations += 1
        return mu

    def advance(self, dt: float, mu: float) -> None:
        """``Delta += dt mu`` (22b in continuous form).

        Raises:
            InputError: ``dt`` is negative or the new Delta is not finite (Delta unchanged).
        """
        new = laws.delta_step(self.delta, dt, mu)
        if not (dt >= 0.0 and math.isfinite(new)):
            raise InputError(f'Delta + dt mu = {self.delta!r} + {dt!r} * {mu!r} is not a finite '
                             'step forward in time')
        self.delta = new

    def step(self, mu_cmd: float, y: float, dt: float) -> float:
        """:meth:`choose` then :meth:`advance` by ``dt``; returns the mu applied."""
        mu = self.choose(mu_cmd, y, dt)
        self.advance(dt, mu)
        return mu
