"""The plant's hull marker on ``visualization/hull``: the ``hull.*`` parameters and the
publisher (the message itself: :func:`los_mpc_guidance.hull_marker.hull_marker`).

The marker goes out with every n-th odometry (n = ``odom_rate / hull.rate`` rounded, at least
1), the first with the odometry of t = 0, stamped like that odometry: at ``hull.rate`` = 10 Hz
and ``odom_rate`` = 50 Hz, at t = 0, 0.1, 0.2, ... s of the plant's clock (simulated time with
``publish_clock``). Nothing reads it back: it does not touch the plant's state or its steps.
"""

from __future__ import annotations

from typing import Any, Sequence

from visualization_msgs.msg import Marker

from .. import contract as c
from ..hull_marker import HullParams, hull_marker
from .common import Outputs
from .params import Group, Meta

HULL = Group('hull', HullParams, {
    'length': Meta("hull marker: the outline's length, m (default Cybership II's, "
                   'config/vessels/cybership2.yaml)', 0.0, 1000.0, read_only=True),
    'beam': Meta("hull marker: the outline's beam, m (default Cybership II's)", 0.0, 1000.0,
                 read_only=True),
    'rate': Meta('hull marker: about how often visualization/hull is published, Hz of the '
                 'plant clock (the odometry rate divided down; 0: not published)', 0.0, 1000.0,
                 read_only=True),
})


class HullOutput:
    """Publishes the hull marker on ``out`` (counted in ``published.<topic>``) with every
    :meth:`HullParams.every`-th odometry."""

    def __init__(self, out: Outputs, hull: HullParams, odom_rate: float, frame_id: str) -> None:
        self._out = out
        self._hull = hull
        self._frame_id = frame_id
        self.every = hull.every(odom_rate)
        self._odom_count = 0
        if self.every:
            out.add(c.HULL, Marker)

    def on_odometry(self, state_ned: Sequence[float], stamp: Any) -> None:
        """After each odometry ``stamp`` (``builtin_interfaces/Time``) of ``state_ned``."""
        if self.every and self._odom_count % self.every == 0:
            ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
            self._out.publish(c.HULL, hull_marker(state_ned, self._hull, ns, self._frame_id))
        self._odom_count += 1
