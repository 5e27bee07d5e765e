"""Cybership II 3-DOF manoeuvring model with the body-frame shift of the paper (eqs. 1-3).

Frames and units (the paper's, Fossen's): the Earth-fixed frame is NED (x north, y east, z down),
the body frame is forward-starboard-down (u forward, v to starboard, r clockwise seen from above),
SI units and radians. ``eta = [x, y, psi]``, ``nu = [u, v, r]``, input ``T = [T_u, T_r]`` (surge
force in N, rudder input in N m: with ``N_delta = 1`` it is the yaw moment it makes).

Model (Fossen form, linear damping only, as the paper's (3b) is linear in v and r)::

    eta_dot = R(psi) nu                                  (1)
    M nu_dot + C(nu) nu + D nu = B T                     (2)
    B = [[1, 0], [0, Y_delta], [0, N_delta]]

Body-frame shift: the origin is moved forward by ``eps`` so that the inputs do not enter the
sway equation (``nu = H nu_P``, ``M_P = H^T M H``, ``D_P = H^T D H``, ``B_P = H^T B``, C keeps its
skew form with M_P's entries). Then (3)::

    u_dot = F_u(u, v, r) + tau_u                         (3a)
    v_dot = Y(u) v + X(u) r                              (3b)
    r_dot = F_r(u, v, r) + tau_r                         (3c)

Calibration (see ``shared/spec/vessel_model.md``): the paper takes M, C, D "from Fredriksen and
Pettersen (2006)" and states X(0.2) = -0.144, Y(0.2) = -0.093. No published Cybership II set
gives both: the identification of Skjetne, Smogeli and Fossen (2004) gives X(0.2) = -0.376,
Y(0.2) = -0.036 after the shift. We keep every published entry and change only the two linear
sway-row damping terms d22 = -Y_v and d23 = -Y_r (original frame), solved exactly from the two
target numbers: d22 = 2.8359539, d23 = -0.5387233. D stays dissipative. With exact cancellation
in the autopilot (4)-(5) the guided closed loop depends only on u_d, X(u_d), Y(u_d), the gains
and Delta(t), so this reproduces the paper's experiment while the plant keeps the full model.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError
from . import laws
from .laws import FLOAT

FloatArray = NDArray[np.float64]

#: Published damping entries (Skjetne, Smogeli, Fossen 2004) that the calibration replaces.
PUBLISHED_D22 = 0.8896
PUBLISHED_D23 = 7.25


@dataclass(frozen=True)
class VesselParams:
    """Rigid-body, added-mass, damping and actuator coefficients of (2), original body frame.

    Defaults: Cybership II, calibrated to the paper's X(u_d), Y(u_d) (module docstring).
    ``M = [[m11,0,0],[0,m22,m23],[0,m23,m33]]`` in kg, kg m, kg m^2;
    ``D = [[d11,0,0],[0,d22,d23],[0,d32,d33]]`` in kg/s, kg m/s, kg m^2/s.

    Actuator limits ``|T_u| <= max_thrust_u`` (N) and ``|T_r| <= max_thrust_r`` (N m): the
    autopilot saturates what it commands and the plant what it applies (both count it). The
    paper assumes none; its experiment commands at most 1.53 N and 17.5 N m (the first second,
    a 34-deg heading error times k_psi). Defaults:

    - ``max_thrust_u = 2.0`` N: the order of the surge force of Cybership II's two main
      propellers as quoted for Skjetne, Smogeli and Fossen (2004) in issue 10 ("about 2 N"; not
      re-derived here from that paper's thrust coefficients). It does not bite in the paper's
      experiment.
    - ``max_thrust_r = 20.0`` N m: a conservative bound, **not** a hardware figure - the
      smallest round bound above the 17.5 N m the paper's experiment commands, so it catches a
      runaway control law without changing the paper's results. A real Cybership II makes far
      less yaw moment (two rudders and a bow thruster on a 1.255-m hull); a model-scale study
      should set its own figure, and the paper's initial transient then saturates.
    """

    m11: float = 25.8
    m22: float = 33.8
    m23: float = 1.0115
    m33: float = 2.76
    d11: float = 0.72
    d22: float = 2.8359539  # calibrated (published 0.8896)
    d23: float = -0.5387233  # calibrated (published 7.25)
    d32: float = 0.0313
    d33: float = 1.9
    y_delta: float = -0.2
    n_delta: float = 1.0
    max_thrust_u: float = 2.0  # N
    max_thrust_r: float = 20.0  # N m

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not math.isfinite(value):
                raise ParameterError(f'vessel.{f.name} = {value!r} must be a finite number')
        for name in ('m11', 'm22', 'm33', 'd11', 'max_thrust_u', 'max_thrust_r'):
            if getattr(self, name) <= 0.0:
                raise ParameterError(f'vessel.{name} = {getattr(self, name)} must be > 0')
        if np.any(np.linalg.eigvalsh(self.mass_matrix()) <= 0.0):
            raise ParameterError(
                f'vessel: the mass matrix M must be positive definite (m22 m33 > m23^2); got '
                f'm22={self.m22}, m23={self.m23}, m33={self.m33}')
        denom = self.m22 * self.n_delta - self.m23 * self.y_delta
        if abs(denom) < 1e-12:
            raise ParameterError(
                'vessel: m22 N_delta - m23 Y_delta must not be 0 (the body-frame shift is undefined)')

    def saturate(self, t_u: float, t_r: float) -> tuple[float, float]:
        """``(T_u, T_r)`` limited to ``[-max_thrust_u, max_thrust_u] x [-max_thrust_r,
        max_thrust_r]``."""
        return laws.saturate(t_u, t_r, self.max_thrust_u, self.max_thrust_r, FLOAT)

    def mass_matrix(self) -> FloatArray:
        return np.array([[self.m11, 0.0, 0.0], [0.0, self.m22, self.m23], [0.0, self.m23, self.m33]])

    def damping_matrix(self) -> FloatArray:
        return np.array([[self.d11, 0.0, 0.0], [0.0, self.d22, self.d23], [0.0, self.d32, self.d33]])

    def is_dissipative(self) -> bool:
        """True if the symmetric part of D is positive definite (the calibrated set is; the
        published identification, with d23 = 7.25 and d32 = 0.0313, is not)."""
        d = self.damping_matrix()
        return bool(np.all(np.linalg.eigvalsh(0.5 * (d + d.T)) > 0.0))

    def input_matrix(self) -> FloatArray:
        return np.array([[1.0, 0.0], [0.0, self.y_delta], [0.0, self.n_delta]])

    def replace(self, **changes: Any) -> 'VesselParams':
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


class VesselModel:
    """The shifted-frame model (3) of a :class:`VesselParams`, derived once.

    Velocities ``nu = [u, v, r]`` are those of the shifted point P (``eps`` metres ahead of the
    original origin); the pose ``eta`` is the pose of P. All quantities SI, NED/FRD.
    """

    def __init__(self, params: VesselParams | None = None) -> None:
        self.params = params if params is not None else VesselParams()
        p = self.params
        #: body-frame shift (m) that removes the inputs from sway
        self.eps = (p.m23 * p.n_delta - p.m33 * p.y_delta) / (p.m22 * p.n_delta - p.m23 * p.y_delta)
        h = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, -self.eps], [0.0, 0.0, 1.0]])
        self.M_P: FloatArray = h.T @ p.mass_matrix() @ h
        self.D_P: FloatArray = h.T @ p.damping_matrix() @ h
        self.B_P: FloatArray = h.T @ p.input_matrix()
        self.M_P_inv: FloatArray = np.linalg.inv(self.M_P)
        #: M_P^-1 B_P: maps T = [T_u, T_r] to accelerations [tau_u, tau_v, tau_r] (tau_v = 0)
        self.G: FloatArray = self.M_P_inv @ self.B_P
        self._G_ur_inv: FloatArray = np.linalg.inv(self.G[[0, 2], :])

        # Python floats, not numpy scalars: the same IEEE arithmetic, but an overflow gives inf
        # without a RuntimeWarning (the callers check the results, see guidance.py)
        m11 = float(self.M_P[0, 0])
        m22, m23, m33 = (float(self.M_P[1, 1]), float(self.M_P[1, 2]),
                         float(self.M_P[2, 2]))
        d11 = float(self.D_P[0, 0])
        d22, d23, d32, d33 = (float(self.D_P[1, 1]), float(self.D_P[1, 2]),
                              float(self.D_P[2, 1]), float(self.D_P[2, 2]))
        det = m22 * m33 - m23 ** 2
        # (3b): X(u) = x1 u + x0, Y(u) = y1 u + y0 (vessel_model.md, primes = shifted entries)
        self.x1 = (m23 ** 2 - m11 * m33) / det
        self.x0 = (d33 * m23 - d23 * m33) / det
        self.y1 = (m22 - m11) * m23 / det
        self.y0 = -(d22 * m33 - d32 * m23) / det
        # (3a): F_u = (m22 v r + m23 r^2 - d11 u) / m11
        fu = (m22 / m11, m23 / m11, -d11 / m11)
        # (3c): F_r = (c_uv u v + c_ur u r + c_v v + c_r r) / det
        fr = (
            (m11 - m22) * m22 / det,
            (m11 - m22) * m23 / det,
            (m23 * d22 - m22 * d32) / det,
            (m23 * d23 - m22 * d33) / det,
        )
        #: the numbers of (2)-(3) for :mod:`.laws` (the same floats)
        self.coeffs = laws.VesselCoeffs(
            *fu, *fr, self.x1, self.x0, self.y1, self.y0,
            *(x for row in self._G_ur_inv.tolist() for x in row), p.max_thrust_u, p.max_thrust_r,
            *(x for mat in (self.M_P, self.D_P, self.B_P, self.M_P_inv)
              for row in mat.tolist() for x in row))

    # --- the paper's (3) -------------------------------------------------------------------
    def X(self, u: Any) -> Any:
        """X(u) of (3b), 1/s... (r coefficient of v_dot, units m/s per rad/s per s)."""
        return laws.sway_coefficients(self.coeffs, u)[0]

    def Y(self, u: Any) -> Any:
        """Y(u) of (3b), 1/s (v coefficient of v_dot)."""
        return laws.sway_coefficients(self.coeffs, u)[1]

    def F_u(self, u: Any, v: Any, r: Any) -> Any:
        """F_u(u, v, r) of (3a), m/s^2."""
        return laws.surge_force(self.coeffs, u, v, r)

    def F_r(self, u: Any, v: Any, r: Any) -> Any:
        """F_r(u, v, r) of (3c), rad/s^2."""
        return laws.yaw_force(self.coeffs, u, v, r)

    def thrust_from_tau(self, tau_u: float, tau_r: float) -> tuple[float, float]:
        """The inputs ``T = [T_u, T_r]`` that make the accelerations ``[tau_u, tau_r]`` of (3)."""
        return laws.thrust_from_tau(self.coeffs, tau_u, tau_r)

    def X_d(self, u_d: float) -> float:
        """X_d = -X(u_d) (Assumption 1 needs X_d > 0)."""
        return -float(self.X(u_d))

    def Y_d(self, u_d: float) -> float:
        """Y_d = -Y(u_d) (Assumption 1 needs Y_d > 0)."""
        return -float(self.Y(u_d))

    # --- full model (2) in the shifted frame ------------------------------------------------
    def coriolis(self, nu: FloatArray) -> FloatArray:
        """C_P(nu): skew-symmetric Coriolis-centripetal matrix built from M_P's entries."""
        u, v, r = nu
        m11, m22, m23 = self.M_P[0, 0], self.M_P[1, 1], self.M_P[1, 2]
        c13 = -m22 * v - m23 * r
        c23 = m11 * u
        return np.array([[0.0, 0.0, c13], [0.0, 0.0, c23], [-c13, -c23, 0.0]])

    def nu_dot_matrix(self, nu: FloatArray, thrust: FloatArray) -> FloatArray:
        """``M_P^-1 (B_P T - C_P(nu) nu - D_P nu)``: the full model (2), evaluated directly with
        matrices (the reference the derived forms are tested against)."""
        return self.M_P_inv @ (self.B_P @ thrust - self.coriolis(nu) @ nu - self.D_P @ nu)

    def nu_dot(self, u: float, v: float, r: float, t_u: float, t_r: float) -> tuple[float, float, float]:
        """The full model (2) in the shifted frame, scalar arithmetic (about 20x faster than
        :meth:`nu_dot_matrix` for one state; same numbers)."""
        return laws.nu_dot(self.coeffs, u, v, r, t_u, t_r)


def rotation(psi: float) -> FloatArray:
    """R(psi) of (1): body (FRD) to NED, yaw only."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class PlantState:
    """State of the simulated vessel: ``eta = [x, y, psi]`` (NED, m, rad) and ``nu = [u, v, r]``
    (FRD, relative to the water, m/s and rad/s) of the shifted point P."""

    eta: FloatArray
    nu: FloatArray

    def vector(self) -> FloatArray:
        return np.concatenate([self.eta, self.nu])

    @staticmethod
    def from_vector(xv: FloatArray) -> 'PlantState':
        return PlantState(eta=np.array(xv[:3], dtype=float), nu=np.array(xv[3:6], dtype=float))


def plant_rhs(model: VesselModel, xv: Sequence[float], thrust: Sequence[float],
              current_ned: Sequence[float] | None = None) -> list[float]:
    """Right-hand side of (1)-(2) for ``xv = [x, y, psi, u, v, r]`` and ``T = [T_u, T_r]``.

    ``current_ned`` is an optional constant, irrotational ocean current ``[V_N, V_E]`` (m/s): then
    ``nu`` is the velocity relative to the water and ``eta_dot = R(psi) nu + [V_N, V_E, 0]``
    (Fossen 2011, sec. 10.3). A pure function: the integrator is separate (``integrators.py``).
    """
    return laws.plant_rhs(model.coeffs, xv, thrust[0], thrust[1], current_ned, FLOAT)
