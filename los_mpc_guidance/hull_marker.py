"""The vessel's hull as a ``visualization_msgs/Marker`` (ROS-light: message types, no rclpy).

The outline is a closed ``LINE_STRIP`` in ``base_link`` (FLU: x forward, y to port), centred on
the odometry's origin: a transom stern at ``x = -length/2``, parallel sides ``beam`` apart up to
``x = length/2 - BOW_FRACTION length``, then an elliptical bow closing at the stem
``(length/2, 0)``. The marker's pose is the vessel's pose in ``odom`` (ENU, the pose of
``odom``'s own odometry, core/frames.py), so a viewer (Foxglove, RVIZ) draws it where and how
the vessel lies: with psi = 0 (north, NED) the bow points to +y of ``odom``, with psi = pi/2
(east) to +x.

:func:`hull_outline` and :func:`hull_points_enu` are plain geometry (m, rad); :func:`hull_marker`
builds the message from a plant state ``[x, y, psi, u, v, r]`` (NED/FRD, the core's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from visualization_msgs.msg import Marker

from .core import frames, timebase
from .errors import ParameterError

#: the share of the hull length taken by the bow's curve (the rest has parallel sides)
BOW_FRACTION = 0.3
#: points of each side of the bow's curve, between the shoulder and the stem
BOW_POINTS = 4
#: the marker's namespace and id (one marker per vessel: each message replaces the last)
NAMESPACE = 'hull'
MARKER_ID = 0
#: RGBA of the outline
COLOR = (0.84, 0.15, 0.16, 1.0)


@dataclass(frozen=True)
class HullParams:
    """The hull marker: ``length`` and ``beam`` (m) of the outline and ``rate`` (Hz of the
    plant's clock, simulated under lockstep; 0: no marker).

    The defaults are Cybership II's: length 1.255 m (config/vessels/cybership2.yaml), beam
    0.29 m (Skjetne, Smogeli, Fossen 2004). For another vessel set its own (the Otter:
    2.0 m x 1.08 m).
    """

    length: float = 1.255
    beam: float = 0.29
    rate: float = 10.0

    def __post_init__(self) -> None:
        for name in ('length', 'beam'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise ParameterError(f'hull.{name} = {value!r} must be a finite length > 0 (m)')
        if not (isinstance(self.rate, (int, float)) and math.isfinite(self.rate)
                and self.rate >= 0.0):
            raise ParameterError(f'hull.rate = {self.rate!r} must be finite and >= 0 (Hz; 0: '
                                 'no hull marker)')

    def every(self, odom_rate: float) -> int:
        """Publish the marker with every n-th odometry (n >= 1; 0 when ``rate`` is 0): the
        odometry rate (Hz) divided down to about ``rate``."""
        if self.rate == 0.0:
            return 0
        return max(1, int(round(odom_rate / self.rate)))


def hull_outline(length: float, beam: float) -> list[tuple[float, float]]:
    """The closed outline in ``base_link`` (FLU, m): from the stem along the port side to the
    stern and back along starboard; the last point is the first."""
    half_l, half_b = 0.5 * length, 0.5 * beam
    shoulder = half_l - BOW_FRACTION * length
    # the bow on port, shoulder -> stem: an ellipse quadrant, semi-axes half_l - shoulder, half_b
    bow = [(shoulder + (half_l - shoulder) * math.sin(a), half_b * math.cos(a))
           for a in (0.5 * math.pi * k / BOW_POINTS for k in range(BOW_POINTS))]
    port = list(reversed(bow)) + [(-half_l, half_b)]
    starboard = [(x, -y) for x, y in reversed(port)]
    stem = (half_l, 0.0)
    return [stem] + port + starboard + [stem]


def hull_points_enu(x: float, y: float, yaw: float,
                    outline: Sequence[tuple[float, float]]) -> list[tuple[float, float]]:
    """``outline`` (``base_link``, m) placed at ``(x, y)`` with ``yaw`` (ENU ``odom``, m, rad):
    where the marker's points lie in ``odom`` once a viewer applies its pose."""
    c, s = math.cos(yaw), math.sin(yaw)
    return [(x + c * px - s * py, y + s * px + c * py) for px, py in outline]


def hull_marker(state_ned: Sequence[float], hull: HullParams, stamp_ns: int,
                frame_id: str = 'odom') -> Marker:
    """The hull marker of the plant state ``[x, y, psi, u, v, r]`` (NED/FRD: m, rad, ...) at
    ``stamp_ns`` (ns of the plant's clock), in ``frame_id`` (ENU): pose = the vessel's, points
    = :func:`hull_outline` (``base_link``), line width a tenth of the beam."""
    f = frames.odometry_fields(state_ned)
    msg = Marker()
    msg.header.frame_id = frame_id
    sec, nanosec = timebase.split_ns(int(stamp_ns))
    msg.header.stamp = Time(sec=sec, nanosec=nanosec)
    msg.ns = NAMESPACE
    msg.id = MARKER_ID
    msg.type = Marker.LINE_STRIP
    msg.action = Marker.ADD
    msg.pose.position.x, msg.pose.position.y = f.x, f.y
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = f.qx, f.qy, f.qz, f.qw
    msg.scale.x = 0.1 * hull.beam
    msg.color.r, msg.color.g, msg.color.b, msg.color.a = COLOR
    msg.points = [Point(x=float(px), y=float(py), z=0.0)
                  for px, py in hull_outline(hull.length, hull.beam)]
    return msg
