"""The guided closed loop in the paper's cascade coordinates (13)-(18), for the MPC's prediction.

State ``s = [y, v, xi_u, xi_psi, xi_r, Delta]`` with ``xi = [u - u_d, psi - psi_d, r - psi_d_dot]``
(13) and input ``mu = Delta_dot`` (18). Under the autopilot (4)-(5) with exact cancellation::

    xi_dot = [[-k_u, 0, 0], [0, 0, 1], [0, -k_psi, -k_r]] xi                 (13)
    psi = psi_d + xi_psi,  psi_d = -atan(y / Delta)                         (6)
    y_dot = u sin(psi) + v cos(psi)                                        (1b)
    r = psi_d_dot + xi_r,  psi_d_dot = -(Delta y_dot - y mu) / (Delta^2 + y^2)
    v_dot = Y(u) v + X(u) r                                               (3b)
    Delta_dot = mu

The functions use arithmetic and ``lib.sin/cos/atan`` only, so the same code evaluates floats
(``math``) and builds CasADi expressions (``casadi``): the MPC predicts with the equations the
plant and autopilot run.

When mu switches at a sample, psi_d_dot jumps by ``y (mu_new - mu_old) / (Delta^2 + y^2)``; the
yaw rate r cannot jump, so xi_r jumps by the opposite amount (:func:`xi_r_jump`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import ModuleType
from typing import Any, Sequence

import numpy as np

from .guidance import GuidanceParams, los_reference, wrap_angle
from .laws import body_to_ned
from .model import VesselModel


@dataclass(frozen=True)
class ClosedLoopConstants:
    """The numbers the cascade depends on: u_d, gains, and X(u) = x1 u + x0, Y(u) = y1 u + y0."""

    u_d: float
    k_u: float
    k_psi: float
    k_r: float
    x0: float
    x1: float
    y0: float
    y1: float

    @staticmethod
    def from_model(model: VesselModel, guidance: GuidanceParams) -> 'ClosedLoopConstants':
        return ClosedLoopConstants(u_d=guidance.u_d, k_u=guidance.k_u, k_psi=guidance.k_psi,
                                   k_r=guidance.k_r, x0=model.x0, x1=model.x1,
                                   y0=model.y0, y1=model.y1)


def yv_rhs(y: Any, v: Any, xi_u: Any, xi_psi: Any, xi_r: Any, delta: Any, mu: Any,
           c: ClosedLoopConstants, lib: ModuleType = math) -> tuple[Any, Any]:
    """``(y_dot, v_dot)`` of the cascade: (1b) and (3b) with psi and r from (6) and xi."""
    u = c.u_d + xi_u
    psi = -lib.atan(y / delta) + xi_psi
    y_dot = body_to_ned(u, v, lib.cos(psi), lib.sin(psi))[1]  # (1b)
    psi_d_dot = -(delta * y_dot - y * mu) / (delta * delta + y * y)
    r = psi_d_dot + xi_r
    return y_dot, (c.y1 * u + c.y0) * v + (c.x1 * u + c.x0) * r


def xi_matrix(c: ClosedLoopConstants) -> np.ndarray:
    """The matrix of (13): ``xi_dot = A_xi xi``."""
    return np.array([[-c.k_u, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -c.k_psi, -c.k_r]])


def cascade_rhs(s: Sequence[Any], mu: Any, c: ClosedLoopConstants,
                lib: ModuleType = math) -> list[Any]:
    """``s_dot`` of the cascade (module docstring) as a list of 6 components."""
    y, v, xi_u, xi_psi, xi_r, delta = (s[i] for i in range(6))
    y_dot, v_dot = yv_rhs(y, v, xi_u, xi_psi, xi_r, delta, mu, c, lib)
    return [y_dot, v_dot, -c.k_u * xi_u, xi_r, -c.k_psi * xi_psi - c.k_r * xi_r, mu]


def exp_rk4_step(s: Sequence[Any], mu: Any, h: float, c: ClosedLoopConstants,
                 lib: ModuleType = math) -> list[Any]:
    """One step of an exponential RK4 scheme for the cascade.

    The linear, fast part (13) is propagated exactly, ``xi(t + tau) = expm(A_xi tau) xi(t)``, and
    Delta exactly (``Delta + mu tau``); the slow (y, v) part is integrated by classical RK4 using
    the exact xi and Delta at the stage times. Accurate with steps far longer than explicit RK4
    on the whole state allows (A_xi's eigenvalues lie near -3 and -5 1/s).
    """
    y, v, delta = s[0], s[1], s[5]
    xi0 = [s[2], s[3], s[4]]
    from scipy.linalg import expm  # here: a node that builds no MPC does not import scipy
    half, full = expm(xi_matrix(c) * (0.5 * h)), expm(xi_matrix(c) * h)

    def prop(m: np.ndarray) -> list[Any]:
        return [sum(float(m[i, j]) * xi0[j] for j in range(3) if m[i, j] != 0.0) for i in range(3)]

    xi_h, xi_f = prop(half), prop(full)
    d_h, d_f = delta + 0.5 * h * mu, delta + h * mu
    k1 = yv_rhs(y, v, *xi0, delta, mu, c, lib)
    k2 = yv_rhs(y + 0.5 * h * k1[0], v + 0.5 * h * k1[1], *xi_h, d_h, mu, c, lib)
    k3 = yv_rhs(y + 0.5 * h * k2[0], v + 0.5 * h * k2[1], *xi_h, d_h, mu, c, lib)
    k4 = yv_rhs(y + h * k3[0], v + h * k3[1], *xi_f, d_f, mu, c, lib)
    return [y + h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
            v + h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
            xi_f[0], xi_f[1], xi_f[2], d_f]


def cross_track_rate(s: Sequence[Any], c: ClosedLoopConstants, lib: ModuleType = math) -> Any:
    """``y_dot`` (1b) at cascade state ``s`` (does not depend on mu)."""
    return yv_rhs(s[0], s[1], s[2], s[3], 0.0, s[5], 0.0, c, lib)[0]


def xi_r_jump(y: Any, delta: Any, mu_old: Any, mu_new: Any) -> Any:
    """Change of xi_r when mu switches from mu_old to mu_new with r continuous."""
    return -y * (mu_new - mu_old) / (delta * delta + y * y)


def cascade_state(cross_track: float, psi_rel: float, u: float, v: float, r: float,
                  delta: float, mu: float, u_d: float) -> list[float]:
    """The cascade state ``s`` of a measured vessel state (path frame) under the current mu.

    ``xi_psi`` is the wrapped heading error, so a vessel pointing backwards starts at |xi_psi|
    <= pi, as the autopilot sees it.
    """
    y_dot = body_to_ned(u, v, math.cos(psi_rel), math.sin(psi_rel))[1]  # (1b)
    ref = los_reference(cross_track, delta, y_dot, mu)
    return [cross_track, v, u - u_d, wrap_angle(psi_rel - ref.psi_d), r - ref.psi_d_dot, delta]
