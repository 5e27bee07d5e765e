"""Path geometry, line-of-sight guidance (6) and the feedback-linearising autopilot (4)-(5).

Frames: NED Earth-fixed frame, FRD body frame (see ``model.py``). A straight path is a point
``(x0, y0)`` and a course ``chi_p`` (rad, clockwise from north). The paper's path is the x-axis
(``chi_p = 0``); for any other line the cross-track error ``y`` (positive when the vessel is to
starboard of the path direction) and the relative heading ``psi - chi_p`` play the paper's ``y``
and ``psi``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from ..errors import InputError, ParameterError
from .model import VesselModel


def wrap_angle(a: float) -> float:
    """Smallest signed angle: ``a`` (finite) mapped to [-pi, pi)."""
    w = (a + math.pi) % (2.0 * math.pi) - math.pi
    return w - 2.0 * math.pi if w >= math.pi else w  # (-tiny) % 2 pi rounds to 2 pi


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

    def errors(self, x: float, y: float) -> tuple[float, float]:
        """``(along_track, cross_track)`` of the point (x, y), in m.

        ``cross_track = -(x - x0) sin(chi_p) + (y - y0) cos(chi_p)``: the paper's ``y``.
        """
        dx, dy = x - self.x0, y - self.y0
        c, s = math.cos(self.course), math.sin(self.course)
        return dx * c + dy * s, -dx * s + dy * c

    def relative_heading(self, psi: float) -> float:
        """``psi - chi_p`` wrapped to [-pi, pi): the paper's ``psi`` for this path."""
        return wrap_angle(psi - self.course)


@dataclass(frozen=True)
class GuidanceParams:
    """Desired surge speed and autopilot gains of (4)-(5); paper values by default."""

    u_d: float = 0.2  # m/s
    k_u: float = 5.0  # 1/s
    k_psi: float = 10.0  # 1/s^2
    k_r: float = 6.3  # 1/s

    def __post_init__(self) -> None:
        for name in ('u_d', 'k_u', 'k_psi', 'k_r'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ParameterError(f'guidance.{name} = {value!r} must be a finite number > 0'
                                     + (' (the desired surge speed u_d)' if name == 'u_d' else ''))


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
    s = max(abs(y), delta)
    yh, dh = y / s, delta / s
    sd = s * (dh * dh + yh * yh)
    rate = (dh * y_dot - yh * mu) / sd  # (Delta y_dot - y mu) / (Delta^2 + y^2)
    drate = 2.0 * (dh * mu + yh * y_dot) / sd  # d_dot / d
    psi_d_dot = -rate
    psi_d_ddot = -(dh * y_ddot - yh * mu_dot) / sd + rate * drate
    if not (math.isfinite(psi_d_dot) and math.isfinite(psi_d_ddot)):
        raise InputError(f'the LOS rates (6) at y = {y!r}, Delta = {delta!r}, y_dot = {y_dot!r}, '
                         f'mu = {mu!r}, y_ddot = {y_ddot!r} lie beyond the float range')
    return LosReference(psi_d=-math.atan2(y, delta), psi_d_dot=psi_d_dot,
                        psi_d_ddot=psi_d_ddot)


class AutopilotOutput(NamedTuple):
    """One evaluation of (4)-(5)."""

    tau_u: float  # m/s^2, surge acceleration of (3a)
    tau_r: float  # rad/s^2, yaw acceleration of (3c)
    thrust_u: float  # N, surge force T_u
    thrust_r: float  # N m, rudder input T_r
    psi_d: float  # rad, NED heading reference
    psi_d_dot: float  # rad/s
    heading_error: float  # rad, psi - psi_d wrapped


class Autopilot:
    """Feedback-linearising speed and heading autopilot, paper eqs. (4)-(5).

    ``model`` is the autopilot's own (nominal) model: it cancels F_u, F_r of that model; the
    plant may differ (model mismatch). Stateless: every call takes the full state.
    """

    def __init__(self, model: VesselModel, params: GuidanceParams) -> None:
        self.model = model
        self.params = params

    def compute(self, cross_track: float, psi_rel: float, u: float, v: float, r: float,
                delta: float, mu: float, path_course: float = 0.0) -> AutopilotOutput:
        """Commands for the state (y, psi - chi_p, u, v, r), lookahead Delta and mu = Delta_dot.

        (4) ``tau_u = -F_u - k_u (u - u_d)``
        (5) ``tau_r = -F_r + psi_d_ddot - k_psi (psi - psi_d) - k_r (r - psi_d_dot)``
        ``psi_d_ddot`` uses y_ddot from (1b), (3a) under (4) and (3b).

        Raises:
            InputError: an argument is not finite, Delta <= 0, or the commands are not
                representable as floats (e.g. speeds whose squares overflow); it names the
                state. Every output of a call that returns is finite.
        """
        args = (cross_track, psi_rel, u, v, r, delta, mu, path_course)
        if not all(math.isfinite(a) for a in args):
            raise InputError(f'the autopilot (4)-(5) needs a finite state; got (y, psi, u, v, r, '
                             f'Delta, mu, course) = {args}')
        m, p = self.model, self.params
        y = cross_track
        s, c = math.sin(psi_rel), math.cos(psi_rel)
        y_dot = u * s + v * c  # (1b)
        u_err = u - p.u_d
        tau_u = -m.F_u(u, v, r) - p.k_u * u_err  # (4)
        u_dot = -p.k_u * u_err  # (3a) with (4)
        v_dot = m.Y(u) * v + m.X(u) * r  # (3b)
        y_ddot = u_dot * s + u * c * r + v_dot * c - v * s * r
        psi_d, psi_d_dot, psi_d_ddot = los_reference(y, delta, y_dot, mu, y_ddot)  # (6)
        err = wrap_angle(psi_rel - psi_d)
        tau_r = (-m.F_r(u, v, r) + psi_d_ddot - p.k_psi * err
                 - p.k_r * (r - psi_d_dot))  # (5)
        t_u, t_r = m.thrust_from_tau(tau_u, tau_r)
        out = AutopilotOutput(tau_u, tau_r, t_u, t_r, wrap_angle(psi_d + path_course),
                              psi_d_dot, err)
        if not all(math.isfinite(x) for x in out):
            raise InputError(f'the commands (4)-(5) at (y, psi, u, v, r, Delta, mu) = '
                             f'{args[:7]} lie beyond the float range: {out}')
        return out
