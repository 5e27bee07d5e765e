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

from ..errors import ParameterError
from .model import VesselModel


def wrap_angle(a: float) -> float:
    """Smallest signed angle: ``a`` mapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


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
    """
    n = delta * y_dot - y * mu
    d = delta * delta + y * y
    n_dot = delta * y_ddot - y * mu_dot
    d_dot = 2.0 * (delta * mu + y * y_dot)
    return LosReference(
        psi_d=-math.atan(y / delta),
        psi_d_dot=-n / d,
        psi_d_ddot=-(n_dot * d - n * d_dot) / (d * d),
    )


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
        """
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
        return AutopilotOutput(tau_u, tau_r, t_u, t_r, wrap_angle(psi_d + path_course),
                               psi_d_dot, err)
