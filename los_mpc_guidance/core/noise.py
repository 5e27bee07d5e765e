"""Measurement noise on the plant's odometry: seeded, reproducible, zero by default.

The plant's state is exact; what it publishes (``odom``) is a measurement of it. With
:class:`NoiseParams` ``position_std`` (m) and ``heading_std`` (rad) above 0, each published
odometry carries

    x_m = x + n_x,   y_m = y + n_y,   psi_m = psi + n_psi,

with ``n_x, n_y ~ N(0, position_std^2)`` (north and east, NED; isotropic, so the same in the
ENU odom frame) and ``n_psi ~ N(0, heading_std^2)``, independent, white (one draw per odometry
instant). The velocities ``u, v, r`` are not perturbed. The noise is a pure function of
``(seed, stamp)``: the draw for the odometry stamped ``t`` is the first three standard normals
of ``numpy.random.default_rng([seed, t in ns])``. A lockstep run and its headless twin
(:func:`~.simulation.simulate`, which applies :meth:`OdometryNoise.measure` to the state it
hands the controller) therefore see the same numbers at the same stamps, whatever the order of
publication, and a repeated run repeats them to the bit.

With both standard deviations 0 (the default) :meth:`OdometryNoise.measure` returns the state
unchanged (no arithmetic at all), so a run without noise is what it was.

The paper's guarantee (Theorem 1 and the MPC's feasibility, Section 4) is stated for the exact
state: the LOS law (6), the stability set (7)-(12) and the prediction all take the measured
``y`` and ``psi`` as the truth. Noise makes ``y`` jitter inside a band instead of converging to
0 (docs/vessels.md measures the band).

:func:`check_noise_gate` ties the noise to the odometry gate (:mod:`.plausibility`): two
consecutive fixes differ by the noise of both, so the jump rule's ``jump_tolerance`` must be at
least :data:`JUMP_SIGMAS` position standard deviations, else genuine noisy odometry would be
dropped as a jump.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..errors import ParameterError
from .plausibility import PlausibilityParams

#: ``plausibility.jump_tolerance >= JUMP_SIGMAS * position_std``: the distance between two
#: fixes' noise is Rayleigh with scale sqrt(2) position_std, and exceeds 8 position_std with
#: probability exp(-16) = 1.1e-7 per fix.
JUMP_SIGMAS = 8.0
#: ``|heading_std|`` above this (rad, 30 deg) is not odometry noise but a broken compass
MAX_HEADING_STD = math.pi / 6.0


@dataclass(frozen=True)
class NoiseParams:
    """Odometry noise: standard deviations of position (m) and heading (rad), and the seed
    (an integer >= 0) of the draws (module docstring)."""

    position_std: float = 0.0
    heading_std: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ('position_std', 'heading_std'):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                    math.isfinite(v) and v >= 0.0):
                raise ParameterError(f'noise.{name} = {v!r} must be a finite number >= 0 '
                                     '(a standard deviation)')
        if self.heading_std > MAX_HEADING_STD:
            raise ParameterError(f'noise.heading_std = {self.heading_std!r} rad must be <= '
                                 f'{MAX_HEADING_STD:.6f} rad (30 deg): more is not heading noise')
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ParameterError(f'noise.seed = {self.seed!r} must be an integer >= 0')

    @property
    def enabled(self) -> bool:
        """Any noise at all."""
        return self.position_std > 0.0 or self.heading_std > 0.0

    @staticmethod
    def degrees(position_std: float, heading_std_deg: float, seed: int = 0) -> 'NoiseParams':
        """The noise with the heading's standard deviation in degrees."""
        return NoiseParams(position_std, math.radians(heading_std_deg), seed)


class OdometryNoise:
    """The odometry measurement of a plant state under :class:`NoiseParams`."""

    def __init__(self, params: NoiseParams | None = None) -> None:
        self.params = params if params is not None else NoiseParams()

    def draw(self, stamp_ns: int) -> tuple[float, float, float]:
        """``(n_x, n_y, n_psi)`` (m, m, rad) of the odometry stamped ``stamp_ns`` (ns >= 0)."""
        p = self.params
        z = np.random.default_rng([p.seed, int(stamp_ns)]).standard_normal(3)
        return (float(z[0]) * p.position_std, float(z[1]) * p.position_std,
                float(z[2]) * p.heading_std)

    def measure(self, state_ned: Sequence[float], stamp_ns: int) -> Sequence[float]:
        """The measured ``[x, y, psi, u, v, r]`` (NED/FRD) of the plant state at ``stamp_ns``;
        ``state_ned`` itself (not a copy) when there is no noise."""
        if not self.params.enabled:
            return state_ned
        nx, ny, npsi = self.draw(stamp_ns)
        x, y, psi, u, v, r = (float(c) for c in state_ned)
        return np.array([x + nx, y + ny, psi + npsi, u, v, r])


def check_noise_gate(noise: NoiseParams, plausibility: PlausibilityParams | None) -> None:
    """Raise :class:`ParameterError` if the odometry gate would drop genuine noisy odometry:
    ``plausibility.jump_tolerance`` below ``JUMP_SIGMAS * noise.position_std``."""
    if plausibility is None or not noise.position_std > 0.0:
        return
    need = JUMP_SIGMAS * noise.position_std
    if plausibility.jump_tolerance < need:
        raise ParameterError(
            f'noise.position_std = {noise.position_std} m needs plausibility.jump_tolerance >= '
            f'{JUMP_SIGMAS:g} x position_std = {need:g} m (got {plausibility.jump_tolerance} m): '
            'two fixes differ by the noise of both, and the jump rule would drop genuine '
            'odometry')
