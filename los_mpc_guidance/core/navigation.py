"""Navigation as it is at sea: the odometry's own sample grid, its latency and its dropouts.

The plant steps (and the headless loop controls) on a grid of ``step_ns`` ns of simulated time.
A navigation system (a GNSS/INS) samples the vessel on a grid of its own and delivers each
sample later, or not at all. :class:`Navigation` models that, ROS-free, with the timing of
:class:`~.noise.NoiseParams`:

- **rate** (Hz; 0: every step): a sample at each multiple of ``1 / rate``, in whole ns
  (:func:`~.timebase.period_ns`); the period must be a whole number of steps, so every sample
  instant is a step instant (e.g. 10-Hz GNSS on the plant's 50-Hz odometry steps: every 5th);
- **dropout** (a probability per sample, in [0, 1)): a sample is lost when
  ``default_rng([seed, t in ns, 1]).random() < dropout`` (:meth:`~.noise.OdometryNoise.dropped`),
  so which samples are lost is a function of ``(seed, stamp)`` too;
- **latency** (s): a sample taken at ``t_s`` carries the state and noise of ``t_s`` and its
  stamp ``t_s``, and is delivered at the first step at or after ``t_s + latency``;
- the **noise** on its values is :class:`~.noise.OdometryNoise`'s, keyed by the sample's stamp.

:meth:`Navigation.step` is called once per step with the true state and returns the
measurements delivered at that step (oldest first), each ``(stamp_ns, [x, y, psi, u, v, r])``.
The consumer (the autopilot, :class:`~.controller.GuidanceController`) holds the newest one
between deliveries: the commands stay at the control rate, computed from the last fix, and
after ``odom_timeout`` without a fix they are zero (the controller's rule). With the default
parameters every step delivers its own state, unchanged (the same object), so a run without a
navigation timing is what it was, bit for bit.

Both the reference :func:`~.simulation.simulate` and the ``vessel_plant`` node use this object
on the same grid, so the plant's odometry and the headless twin's are the same numbers at the
same stamps. Lockstep serves only a navigation that delivers one fix per step, at its stamp
(:func:`check_lockstep`): the plant steps when the autopilot has answered the odometry of the
step.
"""

from __future__ import annotations

from collections import deque
from typing import Sequence

import numpy as np

from ..errors import ParameterError
from . import timebase
from .noise import NoiseParams, OdometryNoise

Measurement = tuple[int, Sequence[float]]


def sample_period_ns(params: NoiseParams, step_ns: int) -> int:
    """The navigation's sample period in ns on a step grid of ``step_ns`` ns.

    Raises:
        ParameterError: ``1 / rate`` is not a whole number of steps (the rule: every sample
            instant must be a step instant).
    """
    if not params.rate > 0.0:
        return step_ns
    try:
        period = timebase.period_ns(params.rate)
    except ParameterError as err:
        raise ParameterError(f'noise.rate = {params.rate} Hz: {err}') from None
    if period % step_ns != 0:
        raise ParameterError(
            f'noise.rate = {params.rate} Hz: its period {period * 1e-9:g} s must be a whole '
            f'number of odometry steps of {step_ns * 1e-9:g} s (every sample is taken at a '
            'step; the step rate is the plant\'s odom_rate, or the control rate headless)')
    return period


def check_lockstep(params: NoiseParams, step_ns: int) -> None:
    """Raise :class:`ParameterError` unless a lockstep run can serve this navigation: one fix
    per step, stamped with the step (``rate`` 0 or the step rate, ``latency`` 0, ``dropout``
    0). A lockstep step is the odometry of the step and the commands that answer it; a step
    without a fix, or with an older one, would wait for an answer that never comes."""
    bad = []
    if sample_period_ns(params, step_ns) != step_ns:
        bad.append(f'noise.rate = {params.rate} Hz (the step rate is {1e9 / step_ns:g} Hz: '
                   'set the plant\'s odom_rate to it instead)')
    if params.latency > 0.0:
        bad.append(f'noise.latency = {params.latency} s')
    if params.dropout > 0.0:
        bad.append(f'noise.dropout = {params.dropout}')
    if bad:
        raise ParameterError(
            'lockstep needs one odometry per step, stamped with the step (the plant steps when '
            'the autopilot has answered it): ' + ', '.join(bad) + ' cannot be served; run '
            'free (lockstep.enabled: false) or headless (core/navigation.py)')


class Navigation:
    """The odometry a navigation system delivers from the true state (module docstring).

    Args:
        params: the noise and the timing (``rate``, ``latency``, ``dropout``).
        step_ns: the step grid, ns (the plant's odometry period; the control period headless).
    """

    def __init__(self, params: NoiseParams | None, step_ns: int) -> None:
        self.params = params if params is not None else NoiseParams()
        if int(step_ns) <= 0:
            raise ParameterError(f'step_ns = {step_ns} must be a whole number of ns > 0')
        self.step_ns = int(step_ns)
        self.noise = OdometryNoise(self.params)
        self.period_ns = sample_period_ns(self.params, self.step_ns)
        self.latency_ns = timebase.seconds_ns(self.params.latency)
        self._queue: deque[tuple[int, int, Sequence[float]]] = deque()
        self._last: int | None = None
        self._next = 0  # ns: the next sample instant
        #: samples taken, samples lost (dropout), fixes delivered
        self.samples = 0
        self.lost = 0
        self.delivered = 0

    def step(self, t_ns: int, state_ned: Sequence[float]) -> list[Measurement]:
        """The fixes delivered at the step ``t_ns`` (ns) with the true state ``state_ned``
        ([x, y, psi, u, v, r], NED/FRD).

        A step seen before samples nothing new. Without a ``rate`` every new step samples.
        A step off the grid (a plant that follows its node clock) samples when a sample
        instant has passed since the last sample, stamped with the step's own time. A time that went back (a restarted clock) starts afresh: fixes not yet
        delivered are forgotten.
        """
        t_ns = int(t_ns)
        if self._last is not None and t_ns < self._last:
            self._queue.clear()
            self._last, self._next = None, 0
        if self._last is None or t_ns > self._last:
            self._last = t_ns
            if t_ns >= self._next or not self.params.rate > 0.0:
                self._next = (t_ns // self.period_ns + 1) * self.period_ns
                self.samples += 1
                if self.noise.dropped(t_ns):
                    self.lost += 1
                else:
                    meas = self.noise.measure(state_ned, t_ns)
                    if self.latency_ns > 0 and meas is state_ned:
                        meas = np.array(state_ned, dtype=float)  # the state moves on
                    self._queue.append((t_ns + self.latency_ns, t_ns, meas))
        out: list[Measurement] = []
        while self._queue and self._queue[0][0] <= t_ns:
            _, stamp, meas = self._queue.popleft()
            out.append((stamp, meas))
        self.delivered += len(out)
        return out
