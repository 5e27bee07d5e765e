"""The simulated vessel: the full 3-DOF model (1)-(2) integrated at a fixed step, time an argument.

:class:`Plant` holds the state ``[x, y, psi, u, v, r]`` (NED/FRD, of the shifted point P of
``model.py``) and integrates :func:`~.model.plant_rhs` with one of the integrators of
``integrators.py`` in steps of ``dt``, with the commands ``T = [T_u, T_r]`` held over
:meth:`Plant.advance`. Used by the headless simulation (:mod:`.simulation`) and wrapped by the
``vessel_plant`` node: both run exactly this code.

:class:`CommandHold` is the plant's side of command freshness: the newest finite command per
input, replaced by 0 once it is older than ``timeout`` (the autopilot died), counted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from ..errors import InputError, ParameterError
from .integrators import STEPPERS
from .model import VesselModel, plant_rhs


class Plant:
    """State and integration of the vessel (1)-(2).

    Args:
        model: the plant's ("true") vessel model.
        state: initial ``[x, y, psi, u, v, r]`` (NED m, rad; FRD m/s, rad/s; relative to water).
        dt: integration step, s.
        integrator: ``'euler'`` (the paper's) or ``'rk4'``.
        current_ned: constant, irrotational current ``(V_N, V_E)`` in m/s, or None.
    """

    def __init__(self, model: VesselModel, state: Sequence[float], dt: float = 0.005,
                 integrator: str = 'euler',
                 current_ned: tuple[float, float] | None = None) -> None:
        if integrator not in STEPPERS:
            raise ParameterError(f'integrator = {integrator!r} must be one of {sorted(STEPPERS)}')
        if not (math.isfinite(dt) and dt > 0.0):
            raise ParameterError(f'dt = {dt!r} must be a finite number > 0')
        x = np.array(state, dtype=float)
        if x.shape != (6,) or not np.all(np.isfinite(x)):
            raise ParameterError(f'plant state {list(state)} must be 6 finite numbers')
        self.model = model
        self.dt = dt
        self.integrator = integrator
        self._step = STEPPERS[integrator]
        self.state = x
        self.current_ned = current_ned
        #: integration steps taken so far
        self.steps = 0
        #: :meth:`advance` calls whose thrust exceeded the actuator limits (and was saturated)
        self.saturated = 0

    def steps_in(self, duration: float) -> int:
        """How many whole steps of ``dt`` make ``duration`` (s); must be whole."""
        n = duration / self.dt
        k = int(round(n))
        if abs(n - k) > 1e-6:
            raise ParameterError(f'{duration} s is not a whole number of plant steps dt = {self.dt} s')
        return k

    def advance(self, duration: float, thrust: tuple[float, float]) -> None:
        """Integrate ``duration`` s (a whole number of steps) with ``T = thrust`` held, saturated
        to the vessel's actuator limits (``max_thrust_u``, ``max_thrust_r``; counted in
        :attr:`saturated`).

        Raises:
            InputError: a thrust is not finite (nothing is integrated).
        """
        model, current = self.model, self.current_ned
        t_u, t_r = float(thrust[0]), float(thrust[1])
        if not (math.isfinite(t_u) and math.isfinite(t_r)):
            raise InputError(f'thrust ({t_u}, {t_r}) must be finite')
        sat = model.params.saturate(t_u, t_r)
        if sat != (t_u, t_r):
            self.saturated += 1
            t_u, t_r = sat

        def f(xv: np.ndarray) -> np.ndarray:
            return np.asarray(plant_rhs(model, xv, (t_u, t_r), current))
        for _ in range(self.steps_in(duration)):
            self.state = self._step(f, self.state, self.dt)
            self.steps += 1

    def advance_steps(self, n: int, thrust: tuple[float, float]) -> None:
        """Integrate ``n`` steps of ``dt`` with ``T = thrust`` held."""
        self.advance(n * self.dt, thrust)


@dataclass
class CommandHold:
    """The newest command per input, stale after ``timeout`` s (then 0), non-finite ones dropped,
    others saturated to ``limits`` (per key, e.g. the vessel's ``max_thrust_u``,
    ``max_thrust_r``; None: no limit) and counted in :attr:`saturated`.

    ``put(key, value, t)`` stores a command received at time ``t`` (s, the plant's clock);
    ``thrust(t)`` gives ``(T_u, T_r)`` at ``t`` and counts each input going stale once.
    """

    timeout: float
    keys: tuple[str, str] = ('surge', 'rudder')
    limits: tuple[float, float] | None = None
    timeouts: int = 0
    dropped: int = 0
    saturated: int = 0
    _cmd: dict[str, tuple[float, float] | None] = field(default_factory=dict)
    _stale: dict[str, bool] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.limits is not None and not all(math.isfinite(x) and x > 0.0
                                               for x in self.limits):
            raise ParameterError(f'command limits {self.limits} must be finite numbers > 0')
        self._cmd = {k: None for k in self.keys}
        self._stale = {k: True for k in self.keys}

    def put(self, key: str, value: float, t: float) -> None:
        """Store ``value`` for ``key`` at ``t``. Raises :class:`InputError` (counted) if it is not
        finite."""
        if not math.isfinite(value):
            self.dropped += 1
            raise InputError(f'non-finite cmd/{key} ({value})')
        v = float(value)
        if self.limits is not None:
            lim = self.limits[self.keys.index(key)]
            if abs(v) > lim:
                self.saturated += 1
                v = min(max(v, -lim), lim)
        self._cmd[key] = (v, t)

    def forget(self) -> None:
        """Drop every command (a new time base)."""
        for k in self.keys:
            self._cmd[k] = None

    def fresh(self, key: str, t: float) -> bool:
        c = self._cmd[key]
        return c is not None and t - c[1] <= self.timeout

    def thrust(self, t: float) -> tuple[tuple[float, float], list[str]]:
        """``((T_u, T_r), inputs that just went stale)`` at ``t``."""
        out: list[float] = []
        went_stale: list[str] = []
        for k in self.keys:
            fresh = self.fresh(k, t)
            if not fresh and not self._stale[k]:
                self.timeouts += 1
                went_stale.append(k)
            self._stale[k] = not fresh
            c = self._cmd[k]
            out.append(c[0] if fresh and c is not None else 0.0)
        return (out[0], out[1]), went_stale

    def stale(self) -> list[str]:
        """Inputs stale at the last :meth:`thrust`."""
        return [k for k in self.keys if self._stale[k]]

    def value(self, key: str) -> float:
        """The command in force for ``key`` at the last :meth:`thrust` (0 if stale)."""
        c = self._cmd[key]
        return 0.0 if c is None or self._stale[key] else c[0]
