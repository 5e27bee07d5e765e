"""The alarm rule, ROS-free: |y| above ``threshold_m`` for ``hold_s`` once ``arm_after_s`` have
passed (before that the vessel is still converging). Time is an argument (s)."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class MonitorParams:
    threshold_m: float = 0.1
    hold_s: float = 2.0
    arm_after_s: float = 60.0

    def __post_init__(self) -> None:
        for name in ('threshold_m', 'hold_s', 'arm_after_s'):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f'{name} = {v!r} must be a finite number >= 0')


class CrossTrackMonitor:
    """Feed it ``(t, y)``; :attr:`alarm` says whether the vessel has left its path."""

    def __init__(self, params: MonitorParams = MonitorParams()) -> None:
        self.params = params
        self.alarm = False
        self._outside_since: float | None = None
        self.max_abs_y_armed = 0.0

    def update(self, t: float, y: float) -> bool:
        """The alarm state after the sample ``y`` (m) at ``t`` (s)."""
        p = self.params
        if not math.isfinite(y) or t < p.arm_after_s:
            return self.alarm
        self.max_abs_y_armed = max(self.max_abs_y_armed, abs(y))
        if abs(y) > p.threshold_m:
            if self._outside_since is None:
                self._outside_since = t
            if t - self._outside_since >= p.hold_s:
                self.alarm = True
        else:
            self._outside_since = None
            self.alarm = False
        return self.alarm
