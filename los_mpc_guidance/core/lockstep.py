"""The plant's side of the lockstep handshake, ROS-free: one step's answers, and the start barrier.

A lockstep step ``k`` (README, "Two modes") is complete when the commands computed from the
odometry stamped ``t_k`` have arrived and, if ``t_k`` is a multiple of the planner period, the
planner's mu stamped ``t_k`` too. :class:`StepGate` keeps that bookkeeping, matched by stamp
(no ordering between topics is assumed), and says what is still missing; the plant's scheduler
(:class:`~.stepper.Stepper`) feeds it from ``cmd/stamped`` and ``guidance/mu_stamped``. Wall
time is an argument.
:func:`barrier_missing` is the start barrier's rule over the ``stack/ready`` announcements.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Mapping

from ..contract import Ready, same_stamp


def on_grid(t: float, period: float) -> bool:
    """True if ``t`` (s) is a whole multiple of ``period`` (s)."""
    n = t / period
    return abs(n - round(n)) <= 1e-6


@dataclass
class StepGate:
    """What the current lockstep step waits for.

    Args:
        mu_period: the planner period, s.
        with_planner: whether a planner tick's mu is awaited at its instants.
    """

    mu_period: float
    with_planner: bool = True
    stamp: float = math.nan
    since: float = math.nan  # wall s when the step began
    thrust: tuple[float, float] | None = None
    mu_in: bool = True
    active: bool = False
    #: commands whose values were not finite (replaced by 0)
    dropped: int = 0

    def begin(self, stamp: float, wall_now: float) -> None:
        """A new step: the odometry stamped ``stamp`` is (about to be) published."""
        self.stamp, self.since, self.thrust = stamp, wall_now, None
        self.mu_in = not (self.with_planner and on_grid(stamp, self.mu_period))
        self.active = True

    def on_commands(self, stamp: float, t_u: float, t_r: float) -> bool:
        """Commands computed from the odometry stamped ``stamp``; True if they answer this step."""
        if not self.active or not same_stamp(stamp, self.stamp):
            return False
        if not (math.isfinite(t_u) and math.isfinite(t_r)):
            self.dropped += 1
            t_u = t_r = 0.0
        self.thrust = (float(t_u), float(t_r))
        return True

    def on_mu(self, stamp: float) -> bool:
        """The planner's tick stamped ``stamp``; True if it answers this step."""
        if not self.active or not same_stamp(stamp, self.stamp):
            return False
        self.mu_in = True
        return True

    @property
    def complete(self) -> bool:
        return self.active and self.thrust is not None and self.mu_in

    def missing(self) -> str:
        """``'commands'``, ``'mu'`` or ``''`` (nothing, or no step under way)."""
        if not self.active:
            return ''
        if self.thrust is None:
            return 'commands'
        return '' if self.mu_in else 'mu'

    def waited(self, wall_now: float) -> float:
        """Wall seconds since the step began."""
        return wall_now - self.since if self.active else 0.0

    def close(self) -> tuple[float, float]:
        """End a complete step; returns its commands."""
        assert self.complete and self.thrust is not None
        self.active = False
        return self.thrust


def barrier_missing(ready: Mapping[str, Ready], wait_for: Iterable[str], own_name: str,
                    recorder: str = 'mcap_recorder') -> list[str]:
    """Who the start barrier still waits for: each name in ``wait_for`` must have announced
    ``ready``; the recorder's announcement must also list (``matched``) the publishers of every
    other named node and of ``own_name`` (the plant)."""
    want = set(wait_for)
    others = (want | {own_name}) - {recorder}
    out = []
    for name in sorted(want):
        r = ready.get(name)
        if r is None or not r.ready:
            out.append(name)
        elif name == recorder and not others <= set(r.matched):
            out.append(f'{name} (matched {",".join(r.matched) or "-"})')
    return out
