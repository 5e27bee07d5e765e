"""Measurement noise on the plant's odometry: seeded, reproducible, zero by default.

The plant's state is exact; what it publishes (``odom``) is a measurement of it. With
:class:`NoiseParams` ``position_std`` (m) and ``heading_std`` (rad) above 0, each published
odometry carries

    x_m = x + n_x,   y_m = y + n_y,   psi_m = psi + n_psi,

with ``n_x, n_y ~ N(0, position_std^2)`` (north and east, NED; isotropic, so the same in the
ENU odom frame) and ``n_psi ~ N(0, heading_std^2)``, independent, white (one draw per odometry
instant). With ``u_std``, ``v_std`` (m/s) and ``r_std`` (rad/s) above 0 the body velocities
carry ``u_m = u + n_u``, ``v_m = v + n_v``, ``r_m = r + n_r`` as well (FRD; the ENU/FLU wire
conversion flips the signs of v and r, and the noise is symmetric). The noise is a pure function
of ``(seed, stamp)``: the draw for the odometry stamped ``t`` is the first three standard normals
of ``numpy.random.default_rng([seed, t in ns])`` for ``(n_x, n_y, n_psi)`` and the next three
for ``(n_u, n_v, n_r)``.

``rate``, ``latency`` and ``dropout`` are the timing of the navigation (the odometry's own
sample grid, its delay and its lost samples): :mod:`.navigation` applies them. A lockstep run and its headless twin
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
#: ``r_std`` above this (rad/s, 30 deg/s) is not gyro noise
MAX_YAW_RATE_STD = math.pi / 6.0
#: ``latency`` above this (s) is not navigation
MAX_LATENCY = 10.0


@dataclass(frozen=True)
class NoiseParams:
    """Odometry noise: standard deviations of position (m) and heading (rad), and the seed
    (an integer >= 0) of the draws (module docstring); of the velocities u, v (m/s) and r
    (rad/s); and the navigation's timing (:mod:`.navigation`): ``rate`` (Hz, the odometry's
    own sample rate; 0: every odometry step), ``latency`` (s, from a sample to its delivery)
    and ``dropout`` (the probability that a sample is lost, in [0, 1))."""

    position_std: float = 0.0
    heading_std: float = 0.0
    seed: int = 0
    u_std: float = 0.0
    v_std: float = 0.0
    r_std: float = 0.0
    rate: float = 0.0
    latency: float = 0.0
    dropout: float = 0.0

    def __post_init__(self) -> None:
        for name in ('position_std', 'heading_std', 'u_std', 'v_std', 'r_std', 'rate',
                     'latency'):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                    math.isfinite(v) and v >= 0.0):
                raise ParameterError(f'noise.{name} = {v!r} must be a finite number >= 0 '
                                     + ('(a standard deviation)' if name.endswith('_std')
                                        else '(0: none)'))
        if self.r_std > MAX_YAW_RATE_STD:
            raise ParameterError(f'noise.r_std = {self.r_std!r} rad/s must be <= '
                                 f'{MAX_YAW_RATE_STD:.6f} rad/s (30 deg/s): more is not '
                                 'gyro noise')
        if self.latency > MAX_LATENCY:
            raise ParameterError(f'noise.latency = {self.latency!r} s must be <= {MAX_LATENCY:g} '
                                 's: older odometry is not navigation')
        d = self.dropout
        if isinstance(d, bool) or not isinstance(d, (int, float)) or not (
                math.isfinite(d) and 0.0 <= d < 1.0):
            raise ParameterError(f'noise.dropout = {d!r} must be a probability in [0, 1) '
                                 '(1 would lose every sample)')
        if self.heading_std > MAX_HEADING_STD:
            raise ParameterError(f'noise.heading_std = {self.heading_std!r} rad must be <= '
                                 f'{MAX_HEADING_STD:.6f} rad (30 deg): more is not heading noise')
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ParameterError(f'noise.seed = {self.seed!r} must be an integer >= 0')

    @property
    def noisy(self) -> bool:
        """Any noise on the values (position, heading, velocities)."""
        return (self.position_std > 0.0 or self.heading_std > 0.0 or self.velocity_noisy)

    @property
    def velocity_noisy(self) -> bool:
        """Any noise on u, v or r."""
        return self.u_std > 0.0 or self.v_std > 0.0 or self.r_std > 0.0

    @property
    def timed(self) -> bool:
        """A navigation timing of its own: a rate, a latency or dropouts (:mod:`.navigation`)."""
        return self.rate > 0.0 or self.latency > 0.0 or self.dropout > 0.0

    @property
    def enabled(self) -> bool:
        """Anything but perfect odometry: noise on the values or a timing of its own."""
        return self.noisy or self.timed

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

    def draw_all(self, stamp_ns: int) -> tuple[float, float, float, float, float, float]:
        """``(n_x, n_y, n_psi, n_u, n_v, n_r)`` (m, m, rad, m/s, m/s, rad/s) of the odometry
        stamped ``stamp_ns``; the first three are :meth:`draw`'s."""
        p = self.params
        rng = np.random.default_rng([p.seed, int(stamp_ns)])
        z = rng.standard_normal(3)
        w = rng.standard_normal(3)
        return (float(z[0]) * p.position_std, float(z[1]) * p.position_std,
                float(z[2]) * p.heading_std, float(w[0]) * p.u_std, float(w[1]) * p.v_std,
                float(w[2]) * p.r_std)

    def dropped(self, stamp_ns: int) -> bool:
        """Whether the sample at ``stamp_ns`` is lost (probability ``dropout``); drawn from
        its own stream ``default_rng([seed, t in ns, 1])``, independent of the values' noise."""
        p = self.params
        if not p.dropout > 0.0:
            return False
        return bool(np.random.default_rng([p.seed, int(stamp_ns), 1]).random() < p.dropout)

    def measure(self, state_ned: Sequence[float], stamp_ns: int) -> Sequence[float]:
        """The measured ``[x, y, psi, u, v, r]`` (NED/FRD) of the plant state at ``stamp_ns``;
        ``state_ned`` itself (not a copy) when there is no noise."""
        if not self.params.noisy:
            return state_ned
        x, y, psi, u, v, r = (float(c) for c in state_ned)
        if not self.params.velocity_noisy:
            nx, ny, npsi = self.draw(stamp_ns)
            return np.array([x + nx, y + ny, psi + npsi, u, v, r])
        nx, ny, npsi, nu, nv, nr = self.draw_all(stamp_ns)
        return np.array([x + nx, y + ny, psi + npsi, u + nu, v + nv, r + nr])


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
