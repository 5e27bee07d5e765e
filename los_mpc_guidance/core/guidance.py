"""Path geometry, line-of-sight guidance (6), integral LOS and the autopilot (4)-(5).

Frames: NED Earth-fixed frame, FRD body frame (see ``model.py``). A straight path is a point
``(x0, y0)`` and a course ``chi_p`` (rad, clockwise from north). The paper's path is the x-axis
(``chi_p = 0``); for any other line the cross-track error ``y`` (positive when the vessel is to
starboard of the path direction) and the relative heading ``psi - chi_p`` play the paper's ``y``
and ``psi``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

from ..errors import InputError, ParameterError
from . import laws
from .laws import FLOAT
from .model import VesselModel


def wrap_angle(a: float) -> float:
    """Smallest signed angle: ``a`` (finite) mapped to [-pi, pi) (:func:`.laws.wrap`)."""
    return laws.wrap(a, FLOAT)


@dataclass(frozen=True)
class StraightPath:
    """A straight line through ``(x0, y0)`` (NED, m) with course ``course`` (rad, from north)."""

    x0: float = 0.0
    y0: float = 0.0
    course: float = 0.0

    def __post_init__(self) -> None:
        for name in ('x0', 'y0', 'course'):
            if not math.isfinite(getattr(self, name)):
                raise ParameterError(f'path.{name} = {getattr(self, name)!r} must be finite')

    @cached_property
    def coeffs(self) -> laws.PathCoeffs:
        """The line's numbers for :func:`.laws.path_errors` (cos and sin of the course)."""
        return laws.PathCoeffs(self.x0, self.y0, self.course, math.cos(self.course),
                               math.sin(self.course))

    def errors(self, x: float, y: float) -> tuple[float, float]:
        """``(along_track, cross_track)`` of the point (x, y), in m.

        ``cross_track = -(x - x0) sin(chi_p) + (y - y0) cos(chi_p)``: the paper's ``y``
        (:func:`.laws.path_errors`).
        """
        return laws.path_errors(x, y, self.coeffs)

    def point(self, along: float, cross: float = 0.0) -> tuple[float, float]:
        """The point ``along`` m along the line from ``(x0, y0)`` and ``cross`` m to starboard
        of it (NED north, east; the inverse of :meth:`errors`)."""
        c, s = math.cos(self.course), math.sin(self.course)
        return self.x0 + along * c - cross * s, self.y0 + along * s + cross * c

    def relative_heading(self, psi: float) -> float:
        """``psi - chi_p`` wrapped to [-pi, pi): the paper's ``psi`` for this path."""
        return wrap_angle(psi - self.course)


#: ``guidance.mode`` values: the paper's LOS (6), or integral LOS (Borhaug et al. 2008)
GUIDANCE_MODES = ('los', 'ilos')


@dataclass(frozen=True)
class GuidanceParams:
    """Desired surge speed and autopilot gains of (4)-(5); paper values by default.

    ``mode``: ``'los'`` (the paper's (6)) or ``'ilos'``, the integral LOS of Borhaug, Pavlov and
    Pettersen (2008) against a constant current (:func:`ilos_reference`). ``ilos_gain`` is its
    integral gain sigma (m/s, > 0; unused in ``'los'`` mode). Linearised about the path with
    a constant Delta, no current and the heading loop at rest, ILOS gives
    ``y_ddot + (u_d/Delta) y_dot + (u_d sigma/Delta^2) y = 0``: critically damped at
    ``sigma = u_d/4``, the default's 0.05 m/s for u_d = 0.2 m/s (a larger sigma oscillates
    with the same decay rate ``u_d/(2 Delta)``). A current of crab angle beta scales the two
    coefficients by about ``cos(beta)^3`` and ``cos(beta)^2``.
    """

    u_d: float = 0.2  # m/s
    k_u: float = 5.0  # 1/s
    k_psi: float = 10.0  # 1/s^2
    k_r: float = 6.3  # 1/s
    mode: str = 'los'  # 'los' | 'ilos'
    ilos_gain: float = 0.05  # m/s, sigma of ILOS

    def __post_init__(self) -> None:
        for name in ('u_d', 'k_u', 'k_psi', 'k_r', 'ilos_gain'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ParameterError(f'guidance.{name} = {value!r} must be a finite number > 0'
                                     + (' (the desired surge speed u_d)' if name == 'u_d' else '')
                                     + (' (the ILOS integral gain sigma, m/s)'
                                        if name == 'ilos_gain' else ''))
        if self.mode not in GUIDANCE_MODES:
            raise ParameterError(f'guidance.mode = {self.mode!r} must be one of '
                                 f'{list(GUIDANCE_MODES)}')

    def coeffs(self) -> laws.GuidanceCoeffs:
        """The numbers of (4)-(5) and ILOS for :mod:`.laws`."""
        return laws.GuidanceCoeffs(self.u_d, self.k_u, self.k_psi, self.k_r, self.ilos_gain)


class LosReference(NamedTuple):
    """LOS heading (6) and its derivatives, in the path frame (add ``chi_p`` for NED)."""

    psi_d: float  # rad
    psi_d_dot: float  # rad/s
    psi_d_ddot: float  # rad/s^2


def los_reference(y: float, delta: float, y_dot: float, mu: float,
                  y_ddot: float = 0.0, mu_dot: float = 0.0) -> LosReference:
    """LOS angle (6) ``psi_d = -atan(y / Delta)`` and its first two time derivatives.

    With ``Delta_dot = mu``: ``psi_d_dot = -(Delta y_dot - y mu) / (Delta^2 + y^2)``;
    ``psi_d_ddot`` differentiates that once more (``mu_dot`` is 0 for the paper's piecewise
    constant mu). ``y_dot`` is (1b); ``y_ddot`` its derivative.

    Evaluated scaled by ``s = max(|y|, Delta)`` (so ``Delta^2 + y^2`` is never formed: it
    overflows above about 1e154 m and underflows for subnormal inputs)::

        psi_d_dot  = -N / (s D),   psi_d_ddot = -N' / (s D) + (N / (s D)) (D' / (s D))
        D = (Delta/s)^2 + (y/s)^2 in [1, 2],  N = (Delta/s) y_dot - (y/s) mu,
        N' = (Delta/s) y_ddot - (y/s) mu_dot,  D' = 2 ((Delta/s) mu + (y/s) y_dot)

    Raises:
        InputError: an argument is not finite, Delta <= 0 (LOS needs Delta > 0), or a
            derivative lies beyond the float range.
    """
    if not delta > 0.0 or not all(math.isfinite(v) for v in (y, delta, y_dot, mu, y_ddot,
                                                                 mu_dot)):
        raise InputError(f'LOS (6) needs finite inputs and Delta > 0; got y = {y!r}, '
                         f'Delta = {delta!r}, y_dot = {y_dot!r}, mu = {mu!r}, '
                         f'y_ddot = {y_ddot!r}, mu_dot = {mu_dot!r}')
    psi_d, psi_d_dot, psi_d_ddot = laws.los(y, delta, y_dot, mu, y_ddot, mu_dot, FLOAT)
    return LosReference(psi_d=psi_d, psi_d_dot=psi_d_dot, psi_d_ddot=psi_d_ddot)


def los_error(cross_track: float, y_int: float, params: GuidanceParams) -> float:
    """The error the heading law acts on, m: ``y`` in ``'los'`` mode (6), ``e = y + sigma
    y_int`` in ``'ilos'`` mode (:func:`ilos_reference`).

    It is the ``y`` at which Theorem 1's set (11)-(12) is evaluated and from which the MPC
    predicts (the planner's request, the controller's per-step clamp, the checks): in ILOS
    mode the LOS law of (6) acts on e, so the paper's (y, v) system (16)-(17) is the e system
    up to the integral's rate ``sigma y_int_dot`` and the current.
    """
    if params.mode == 'ilos':
        return laws.los_error(cross_track, y_int, params.ilos_gain)
    return cross_track


class IlosReference(NamedTuple):
    """ILOS heading and its derivatives (path frame), and the integral state's rate."""

    ref: LosReference  # psi_d, psi_d_dot, psi_d_ddot of the ILOS law
    y_int_dot: float  # s/s = 1, d y_int / dt
    effective: float  # m, y + sigma y_int: the error the LOS angle acts on


def ilos_reference(y: float, y_int: float, delta: float, y_dot: float, mu: float,
                   y_ddot: float, sigma: float) -> IlosReference:
    """Integral LOS (Borhaug, Pavlov and Pettersen, CDC 2008, eqs. of their Section III) with
    the anti-windup integration rate, and its exact derivatives for the autopilot (5)::

        psi_d     = -atan((y + sigma y_int) / Delta)                  (ILOS heading)
        y_int_dot = Delta y / ((y + sigma y_int)^2 + Delta^2)        (anti-windup rate)

    ``y_int`` (s) is the integral state and ``sigma`` (m/s) its gain; the rate shrinks as the
    error the LOS acts on, ``e = y + sigma y_int``, grows, which keeps the integral from
    winding up far from the path. With ``g = e^2 + Delta^2`` and ``Delta_dot = mu`` (the
    paper's piecewise-constant mu, ``mu_dot = 0``)::

        e_dot      = y_dot + sigma y_int_dot
        y_int_ddot = (mu y + Delta y_dot) / g - Delta y (2 e e_dot + 2 Delta mu) / g^2
        e_ddot     = y_ddot + sigma y_int_ddot

    and psi_d_dot, psi_d_ddot are :func:`los_reference` at ``(e, Delta, e_dot, mu, e_ddot)``
    (the LOS angle of (6) with e in place of y). Evaluated scaled by ``s = max(|e|, Delta)``.
    At ``y_int = 0`` and ``sigma -> 0`` this is (6).

    Raises:
        InputError: an argument is not finite, Delta <= 0 or sigma <= 0, or a value lies
            beyond the float range.
    """
    args = (y, y_int, delta, y_dot, mu, y_ddot, sigma)
    if not (delta > 0.0 and sigma > 0.0 and all(math.isfinite(a) for a in args)):
        raise InputError(f'ILOS needs finite inputs, Delta > 0 and sigma > 0; got (y, y_int, '
                         f'Delta, y_dot, mu, y_ddot, sigma) = {args}')
    e, y_int_dot, e_dot, e_ddot = laws.ilos_errors(y, y_int, delta, y_dot, mu, y_ddot, sigma,
                                                   FLOAT)
    return IlosReference(los_reference(e, delta, e_dot, mu, e_ddot), y_int_dot, e)


class AutopilotOutput(NamedTuple):
    """One evaluation of (4)-(5)."""

    tau_u: float  # m/s^2, surge acceleration of (3a)
    tau_r: float  # rad/s^2, yaw acceleration of (3c)
    thrust_u: float  # N, surge force T_u
    thrust_r: float  # N m, rudder input T_r
    psi_d: float  # rad, NED heading reference
    psi_d_dot: float  # rad/s
    heading_error: float  # rad, psi - psi_d wrapped
    y_int_dot: float = 0.0  # 1, the ILOS integral state's rate (0 in 'los' mode)


class Autopilot:
    """Feedback-linearising speed and heading autopilot, paper eqs. (4)-(5).

    ``model`` is the autopilot's own (nominal) model: it cancels F_u, F_r of that model; the
    plant may differ (model mismatch). Stateless: every call takes the full state.
    """

    def __init__(self, model: VesselModel, params: GuidanceParams) -> None:
        self.model = model
        self.params = params
        self.coeffs = params.coeffs()

    def _reference(self, y: float, y_int: float, delta: float, y_dot: float, mu: float,
                   y_ddot: float) -> tuple[float, float, float, float]:
        """The heading reference of the mode, validated: :func:`los_reference` (6) or
        :func:`ilos_reference` (a :data:`.laws.Reference` for :func:`.laws.autopilot`)."""
        if self.params.mode == 'ilos':
            ilos = ilos_reference(y, y_int, delta, y_dot, mu, y_ddot, self.params.ilos_gain)
            return (*ilos.ref, ilos.y_int_dot)
        return (*los_reference(y, delta, y_dot, mu, y_ddot), 0.0)  # (6)

    def compute(self, cross_track: float, psi_rel: float, u: float, v: float, r: float,
                delta: float, mu: float, path_course: float = 0.0,
                y_int: float = 0.0) -> AutopilotOutput:
        """Commands for the state (y, psi - chi_p, u, v, r), lookahead Delta and mu = Delta_dot.

        (4) ``tau_u = -F_u - k_u (u - u_d)``
        (5) ``tau_r = -F_r + psi_d_ddot - k_psi (psi - psi_d) - k_r (r - psi_d_dot)``
        ``psi_d_ddot`` uses y_ddot from (1b), (3a) under (4) and (3b). In ``'ilos'`` mode psi_d
        and its derivatives are :func:`ilos_reference`'s at the integral state ``y_int`` (s;
        ignored in ``'los'`` mode), and the output carries ``y_int_dot``.

        Raises:
            InputError: an argument is not finite, Delta <= 0, or the commands are not
                representable as floats (e.g. speeds whose squares overflow); it names the
                state. Every output of a call that returns is finite.
        """
        args = (cross_track, psi_rel, u, v, r, delta, mu, path_course, y_int)
        if not all(math.isfinite(a) for a in args):
            raise InputError(f'the autopilot (4)-(5) needs a finite state; got (y, psi, u, v, r, '
                             f'Delta, mu, course, y_int) = {args}')
        out = AutopilotOutput(*laws.autopilot(
            self.model.coeffs, self.coeffs, self._reference, cross_track, psi_rel, u, v, r,
            delta, mu, path_course, y_int, FLOAT))
        if not all(math.isfinite(x) for x in out):
            raise InputError(f'the commands (4)-(5) at (y, psi, u, v, r, Delta, mu) = '
                             f'{args[:7]} lie beyond the float range: {out}')
        return out
