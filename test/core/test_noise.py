"""The odometry noise model (core/noise.py): seeded, keyed by the stamp, reproducible, zero by
default (a run without noise is bit-identical to one with the noise parameters at 0), refused
against the odometry gate, and applied to the measurement only (the plant's state is exact)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from los_mpc_guidance.core.noise import NoiseParams, OdometryNoise
from los_mpc_guidance.core.plausibility import PlausibilityParams
from los_mpc_guidance.core.simulation import SimConfig, simulate
from los_mpc_guidance.errors import ParameterError

NOISY = NoiseParams.degrees(0.5, 1.0, seed=7)
GATE = PlausibilityParams(jump_tolerance=4.0)


@pytest.mark.parametrize('kwargs, match', [
    ({'position_std': -0.1}, r'noise.position_std = -0.1 must be a finite number >= 0'),
    ({'position_std': math.nan}, r'noise.position_std = nan must be a finite'),
    ({'heading_std': math.inf}, r'noise.heading_std = inf must be a finite'),
    ({'heading_std': 0.6}, r'noise.heading_std = 0.6 rad must be <= 0.523599 rad \(30 deg\)'),
    ({'seed': -1}, r'noise.seed = -1 must be an integer >= 0'),
    ({'seed': 1.5}, r'noise.seed = 1.5 must be an integer'),
    ({'seed': True}, r'noise.seed = True must be an integer'),
])
def test_bad_noise_parameters_are_refused_naming_the_rule(kwargs, match) -> None:
    with pytest.raises(ParameterError, match=match):
        NoiseParams(**kwargs)


def test_the_draw_is_a_function_of_seed_and_stamp() -> None:
    a, b = OdometryNoise(NOISY), OdometryNoise(NOISY)
    stamps = [k * 20_000_000 for k in range(50)]
    # the same numbers whatever the order of the draws (a republished odometry, another rate)
    assert [a.draw(s) for s in stamps] == [b.draw(s) for s in reversed(stamps)][::-1]
    other = OdometryNoise(dataclasses.replace(NOISY, seed=8))
    assert all(a.draw(s) != other.draw(s) for s in stamps)
    # consecutive stamps draw independent numbers, x and y independent of each other
    d = np.array([a.draw(s) for s in stamps])
    assert len({tuple(r) for r in d}) == len(stamps)
    assert not np.array_equal(d[:, 0], d[:, 1])


def test_the_draws_have_the_standard_deviations_asked() -> None:
    n = OdometryNoise(NOISY)
    d = np.array([n.draw(k * 20_000_000) for k in range(4000)])
    # 4000 samples: the sample std is within 4 % of the true one with probability > 0.99
    assert d[:, 0].std() == pytest.approx(0.5, rel=0.04)
    assert d[:, 1].std() == pytest.approx(0.5, rel=0.04)
    assert d[:, 2].std() == pytest.approx(math.radians(1.0), rel=0.04)
    assert abs(d[:, 0].mean()) < 0.03 and abs(np.corrcoef(d[:, 0], d[:, 1])[0, 1]) < 0.06


def test_measure_perturbs_position_and_heading_only() -> None:
    state = np.array([1.0, 2.0, 0.3, 0.2, 0.01, -0.02])
    n = OdometryNoise(NOISY)
    m = n.measure(state, 40_000_000)
    nx, ny, npsi = n.draw(40_000_000)
    assert list(m) == [1.0 + nx, 2.0 + ny, 0.3 + npsi, 0.2, 0.01, -0.02]
    assert list(state) == [1.0, 2.0, 0.3, 0.2, 0.01, -0.02]  # the state is not touched
    assert OdometryNoise().measure(state, 0) is state  # no noise: not even a copy


def test_simconfig_refuses_noise_the_gate_would_drop() -> None:
    with pytest.raises(ParameterError, match=r'noise.position_std = 0.5 m needs '
                                             r'plausibility.jump_tolerance >= 8 x position_std'):
        SimConfig(noise=NOISY)  # the default gate: jump_tolerance 1 m
    SimConfig(noise=NOISY, plausibility=GATE)
    SimConfig(noise=NoiseParams.degrees(0.0, 1.0), plausibility=PlausibilityParams())


def test_zero_noise_leaves_a_run_bit_identical_and_noise_is_seeded() -> None:
    base = SimConfig.stack_twin(duration=4.0, plausibility=GATE)

    def run(cfg: SimConfig):  # a fresh MPC each (a reused one differs in the last bits)
        return simulate(cfg)
    plain = run(base)
    zero = run(dataclasses.replace(base, noise=NoiseParams(0.0, 0.0, seed=99)))
    for f in ('x', 'y_ned', 'psi', 'cross_track', 'delta', 'thrust_r', 'sample_mu'):
        assert np.array_equal(getattr(plain, f), getattr(zero, f)), f
    noisy = [run(dataclasses.replace(base, noise=NOISY)) for _ in range(2)]
    for f in ('x', 'y_ned', 'cross_track', 'sample_mu'):
        assert np.array_equal(getattr(noisy[0], f), getattr(noisy[1], f)), f
    other = run(dataclasses.replace(base, noise=dataclasses.replace(NOISY, seed=8)))
    assert not np.array_equal(other.cross_track, noisy[0].cross_track)
    # the controller's y is the measurement: off the true one by the position noise
    path = base.path
    y_true = np.array([path.errors(x, y)[1] for x, y in zip(noisy[0].x, noisy[0].y_ned)])
    err = noisy[0].cross_track - y_true
    assert 0.3 < err.std() < 0.7
    # and at t = 0 by exactly the noise of stamp 0 (across the path, east in NED: course 0)
    assert err[0] == pytest.approx(OdometryNoise(NOISY).draw(0)[1], abs=1e-9)


def test_the_compiled_engine_refuses_noise_naming_it() -> None:
    with pytest.raises(ValueError, match=r"engine='compiled' does not support odometry noise"):
        simulate(SimConfig(duration=1.0, noise=NOISY, plausibility=GATE), engine='compiled')
