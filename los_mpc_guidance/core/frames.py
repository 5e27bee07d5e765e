"""The one place where the wire frames (REP-103/105) meet the core's frames (Fossen, the paper).

Wire (ROS): the ``odom`` frame is ENU (x east, y north, z up), the body frame ``base_link`` is
FLU (x forward, y left, z up); yaw is counter-clockwise from the odom +x axis (east).
Core: the Earth-fixed frame is NED (x north, y east, z down), the body frame FRD (forward,
starboard, down); the heading psi is clockwise from north. Both are right-handed, so::

    x_ned = y_enu           y_ned = x_enu           psi_ned = pi/2 - yaw_enu   (wrapped)
    u_frd = u_flu           v_frd = -v_flu          r_frd   = -r_flu

and the inverse is the same map (it is an involution). A course (direction of a path) converts
like a heading: ``course_ned = pi/2 - course_enu``. Positions in m, angles in rad, speeds in
m/s and rad/s. A yaw-only quaternion is ``(x, y, z, w) = (0, 0, sin(yaw/2), cos(yaw/2))``.

No ROS import: the nodes convert message fields to floats and call these functions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import InputError, ParameterError
from . import laws
from .guidance import StraightPath, wrap_angle  # noqa: F401 (part of this module's API)
from .laws import FLOAT
from .rules import finite_angle

#: a quaternion whose norm differs from 1 by more than this is rejected (not renormalised)
QUATERNION_NORM_TOL = 1e-3


def yaw_enu_to_psi_ned(yaw_enu: float) -> float:
    """Heading psi (NED, rad, clockwise from north) of an ENU yaw (rad, CCW from east)."""
    return laws.enu_heading(yaw_enu, FLOAT)


def psi_ned_to_yaw_enu(psi_ned: float) -> float:
    """ENU yaw (rad, CCW from east) of a NED heading psi (rad, clockwise from north)."""
    return laws.enu_heading(psi_ned, FLOAT)


def enu_to_ned_position(x_enu: float, y_enu: float) -> tuple[float, float]:
    """``(x_ned, y_ned) = (y_enu, x_enu)`` (m)."""
    return y_enu, x_enu


def ned_to_enu_position(x_ned: float, y_ned: float) -> tuple[float, float]:
    """``(x_enu, y_enu) = (y_ned, x_ned)`` (m)."""
    return y_ned, x_ned


def flu_to_frd_velocity(u: float, v_flu: float, r_flu: float) -> tuple[float, float, float]:
    """``(u, v, r)`` FRD from FLU body velocities: u unchanged, v and r change sign."""
    return u, -v_flu, -r_flu


def frd_to_flu_velocity(u: float, v_frd: float, r_frd: float) -> tuple[float, float, float]:
    """``(u, v, r)`` FLU from FRD body velocities: u unchanged, v and r change sign."""
    return u, -v_frd, -r_frd


def check_quaternion(qx: float, qy: float, qz: float, qw: float,
                     tol: float = QUATERNION_NORM_TOL) -> None:
    """Raise :class:`InputError` unless ``(qx, qy, qz, qw)`` is finite with norm 1 within ``tol``
    (a zero quaternion, the default-constructed message field, is rejected)."""
    comps = (qx, qy, qz, qw)
    if not all(math.isfinite(c) for c in comps):
        raise InputError(f'quaternion {comps} is not finite')
    norm = math.sqrt(sum(c * c for c in comps))
    if abs(norm - 1.0) > tol:
        raise InputError(f'quaternion {comps} has norm {norm:.6g}, not 1 (tolerance {tol})')


def quaternion_to_yaw(qx: float, qy: float, qz: float, qw: float) -> float:
    """Yaw (rad, about +z of the frame the quaternion is expressed in) of a unit quaternion.

    The standard ZYX extraction ``atan2(2 (w z + x y), 1 - 2 (y^2 + z^2))``; roll and pitch are
    ignored (a surface vessel). Raises :class:`InputError` for a non-unit or non-finite one.
    """
    check_quaternion(qx, qy, qz, qw)
    return laws.quaternion_yaw(qx, qy, qz, qw, FLOAT)


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """``(x, y, z, w)`` of a rotation by ``yaw`` (rad) about +z."""
    return laws.yaw_quaternion(yaw, FLOAT)


@dataclass(frozen=True)
class NedState:
    """A vessel state in the core's frames: ``x, y`` NED (m), ``psi`` (rad), ``u, v, r`` FRD."""

    x: float
    y: float
    psi: float
    u: float
    v: float
    r: float


def enu_odometry_to_ned(x_enu: float, y_enu: float, qx: float, qy: float, qz: float, qw: float,
                        u: float, v_flu: float, r_flu: float) -> NedState:
    """The core's state from the fields of a ``nav_msgs/Odometry`` (pose in ENU ``odom``, twist in
    FLU ``base_link``). Raises :class:`InputError` for non-finite values or a bad quaternion."""
    vals = (x_enu, y_enu, u, v_flu, r_flu)
    if not all(math.isfinite(c) for c in vals):
        raise InputError(f'odometry has a non-finite position or velocity: {vals}')
    yaw = quaternion_to_yaw(qx, qy, qz, qw)
    x, y = enu_to_ned_position(x_enu, y_enu)
    uu, vv, rr = flu_to_frd_velocity(u, v_flu, r_flu)
    return NedState(x=x, y=y, psi=yaw_enu_to_psi_ned(yaw), u=uu, v=vv, r=rr)


@dataclass(frozen=True)
class EnuPath:
    """A straight path as given on the wire: a point ``(x0, y0)`` in ``odom`` (ENU, m) and a
    ``course`` (rad, ENU yaw: counter-clockwise from the odom +x axis).

    Rules: ``x0``, ``y0`` finite with ``|x0|, |y0| <= 1e150`` m (squares representable; a node
    also asks for them inside ``plausibility.max_position``:
    :func:`~.plausibility.check_point`); ``course`` a finite angle in ``[-2 pi, 2 pi]``
    (:func:`~.rules.finite_angle`), wrapped to [-pi, pi) by :meth:`to_ned`.
    """

    x0: float = 0.0
    y0: float = 0.0
    course: float = 0.0

    def __post_init__(self) -> None:
        for name in ('x0', 'y0'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and not isinstance(value, bool)
                    and math.isfinite(value) and abs(value) <= 1e150):
                raise ParameterError(
                    f'path.{name} = {value!r} must be a finite number of m within 1e150 of '
                    'the odom origin')
        finite_angle('path.course', self.course)

    def to_ned(self) -> StraightPath:
        """The same line as the core's :class:`StraightPath` (NED, course clockwise from north):
        ``(x0_ned, y0_ned) = (y0, x0)``, ``course_ned = pi/2 - course``."""
        x, y = enu_to_ned_position(self.x0, self.y0)
        return StraightPath(x0=x, y0=y, course=yaw_enu_to_psi_ned(self.course))


@dataclass(frozen=True)
class OdometryFields:
    """The fields of a ``nav_msgs/Odometry`` the stack fills: pose in ENU ``odom``, twist in FLU
    ``base_link`` (m, unit quaternion, m/s, rad/s)."""

    x: float
    y: float
    qx: float
    qy: float
    qz: float
    qw: float
    u: float
    v: float
    r: float

    def to_ned(self) -> NedState:
        """What a receiving node makes of these fields (:func:`enu_odometry_to_ned`)."""
        return enu_odometry_to_ned(self.x, self.y, self.qx, self.qy, self.qz, self.qw,
                                   self.u, self.v, self.r)


def odometry_fields(state_ned: object) -> OdometryFields:
    """The odometry fields of a NED/FRD plant state ``[x, y, psi, u, v, r]`` (what the plant
    publishes; the headless twin passes its state through this and :meth:`OdometryFields.to_ned`
    as the wire does)."""
    x, y, psi, u, v, r = (float(c) for c in state_ned)  # type: ignore[attr-defined]
    xe, ye = ned_to_enu_position(x, y)
    q = yaw_to_quaternion(psi_ned_to_yaw_enu(psi))
    uf, vf, rf = frd_to_flu_velocity(u, v, r)
    return OdometryFields(xe, ye, q[0], q[1], q[2], q[3], uf, vf, rf)
