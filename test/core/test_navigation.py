"""Navigation as at sea (core/navigation.py, core/noise.py): velocity noise, the odometry's own
sample rate, latency and dropouts; seeded, keyed by the stamp, the default a no-op to the bit;
refused naming the rule; lockstep's limits; the headless loop under 10-Hz late, lossy fixes."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from los_mpc_guidance.core.navigation import Navigation, check_lockstep
from los_mpc_guidance.core.noise import NoiseParams, OdometryNoise
from los_mpc_guidance.core.plausibility import PlausibilityParams
from los_mpc_guidance.core.simulation import SimConfig, simulate
from los_mpc_guidance.core.vessels import load_vessel
from los_mpc_guidance.errors import ParameterError

STEP = 20_000_000  # ns: the plant's 50-Hz odometry step
GNSS = NoiseParams(position_std=0.5, heading_std=math.radians(1.0), seed=7, u_std=0.05,
                   v_std=0.05, r_std=math.radians(0.5), rate=10.0, latency=0.1, dropout=0.1)


def states(n: int) -> list[np.ndarray]:
    return [np.array([0.1 * k, 0.0, 0.0, 1.0, 0.0, 0.0]) for k in range(n)]


@pytest.mark.parametrize('kwargs, match', [
    ({'u_std': -0.1}, r'noise.u_std = -0.1 must be a finite number >= 0 \(a standard dev'),
    ({'v_std': math.nan}, r'noise.v_std = nan must be a finite number'),
    ({'r_std': 0.6}, r'noise.r_std = 0.6 rad/s must be <= 0.523599 rad/s \(30 deg/s\)'),
    ({'rate': -10.0}, r'noise.rate = -10.0 must be a finite number >= 0 \(0: none\)'),
    ({'latency': math.inf}, r'noise.latency = inf must be a finite number'),
    ({'latency': 11.0}, r'noise.latency = 11.0 s must be <= 10 s'),
    ({'dropout': 1.0}, r'noise.dropout = 1.0 must be a probability in \[0, 1\)'),
    ({'dropout': -0.1}, r'noise.dropout = -0.1 must be a probability'),
    ({'dropout': True}, r'noise.dropout = True must be a probability'),
])
def test_bad_navigation_parameters_are_refused_naming_the_rule(kwargs, match) -> None:
    with pytest.raises(ParameterError, match=match):
        NoiseParams(**kwargs)


def test_default_navigation_delivers_each_step_its_own_state_unchanged() -> None:
    nav = Navigation(NoiseParams(), STEP)
    for k, s in enumerate(states(10)):
        out = nav.step(k * STEP, s)
        assert len(out) == 1 and out[0][0] == k * STEP and out[0][1] is s
    assert nav.step(9 * STEP, states(1)[0]) == []  # a step seen before: nothing new


def test_the_rate_samples_on_its_own_grid_and_must_be_whole_steps() -> None:
    nav = Navigation(NoiseParams(rate=10.0), STEP)
    got = [out for k, s in enumerate(states(26)) for out in nav.step(k * STEP, s)]
    assert [stamp for stamp, _ in got] == [k * 100_000_000 for k in range(6)]
    assert nav.samples == 6 and nav.delivered == 6
    with pytest.raises(ParameterError, match=r'noise.rate = 40.0 Hz: its period 0.025 s '
                                             r'must be a whole number of odometry steps of '
                                             r'0.02 s'):
        Navigation(NoiseParams(rate=40.0), STEP)
    with pytest.raises(ParameterError, match=r'noise.rate = 3.0 Hz: rate 3.0 Hz: the period must '
                                             'be a whole number of ns'):
        Navigation(NoiseParams(rate=3.0), STEP)


def test_off_the_grid_every_step_samples_or_the_first_after_each_sample_instant() -> None:
    ticks = [0, 19_900_000, 40_100_000, 59_000_000, 99_000_000, 101_000_000, 150_000_000,
             210_000_000]
    plain = Navigation(NoiseParams(), STEP)
    assert [st for t in ticks for st, _ in plain.step(t, states(1)[0])] == ticks
    gnss = Navigation(NoiseParams(rate=10.0), STEP)
    assert [st for t in ticks for st, _ in gnss.step(t, states(1)[0])] == [
        0, 101_000_000, 210_000_000]
    # a clock that went back starts afresh
    assert [st for st, _ in gnss.step(5_000_000, states(1)[0])] == [5_000_000]


def test_latency_delivers_the_sample_later_with_its_own_stamp_and_state() -> None:
    nav = Navigation(NoiseParams(rate=10.0, latency=0.05), STEP)
    xs = states(30)
    when = {}
    for k, s in enumerate(xs):
        for stamp, meas in nav.step(k * STEP, s):
            when[stamp] = k * STEP
            assert list(meas) == list(xs[stamp // STEP])  # the state of its stamp
    # 50 ms after the sample: the first 50-Hz step at or after it is 60 ms later
    assert when == {k * 100_000_000: k * 100_000_000 + 60_000_000 for k in range(6)}


def test_dropouts_are_seeded_by_stamp_with_the_probability_asked() -> None:
    p = NoiseParams(dropout=0.2, seed=3)
    n = 5000
    lost = [OdometryNoise(p).dropped(k * STEP) for k in range(n)]
    # binomial(5000, 0.2): sd 28; 5 sd
    assert abs(sum(lost) - 0.2 * n) < 5 * math.sqrt(n * 0.2 * 0.8)
    again = [OdometryNoise(p).dropped(k * STEP) for k in reversed(range(n))][::-1]
    assert lost == again
    other = [OdometryNoise(dataclasses.replace(p, seed=4)).dropped(k * STEP) for k in range(n)]
    assert other != lost
    nav = Navigation(p, STEP)
    got = [stamp for k, s in enumerate(states(200)) for stamp, _ in nav.step(k * STEP, s)]
    assert got == [k * STEP for k in range(200) if not lost[k]]
    assert nav.lost == sum(lost[:200]) and nav.samples == 200


def test_velocity_noise_keeps_the_position_draw_and_has_the_stds_asked() -> None:
    p = dataclasses.replace(GNSS, rate=0.0, latency=0.0, dropout=0.0)
    n = OdometryNoise(p)
    d = np.array([n.draw_all(k * STEP) for k in range(4000)])
    assert [tuple(r[:3]) for r in d[:50]] == [n.draw(k * STEP) for k in range(50)]
    # 4000 samples: within 4 % with probability > 0.99
    for i, std in ((3, 0.05), (4, 0.05), (5, math.radians(0.5))):
        assert d[:, i].std() == pytest.approx(std, rel=0.04)
    state = np.array([1.0, 2.0, 0.3, 0.2, 0.01, -0.02])
    m = n.measure(state, 40_000_000)
    e = n.draw_all(40_000_000)
    assert list(m) == [c + dc for c, dc in zip(state, e)]
    # position-only noise leaves the velocities exact, as before
    m0 = OdometryNoise(dataclasses.replace(p, u_std=0.0, v_std=0.0, r_std=0.0)).measure(
        state, 40_000_000)
    assert list(m0[3:]) == [0.2, 0.01, -0.02] and list(m0[:3]) == list(m[:3])


def test_lockstep_serves_only_one_fix_per_step() -> None:
    check_lockstep(dataclasses.replace(GNSS, rate=0.0, latency=0.0, dropout=0.0), STEP)
    check_lockstep(NoiseParams(rate=50.0), STEP)
    with pytest.raises(ParameterError, match=r'lockstep needs one odometry per step, stamped '
                                             r'with the step .*noise.rate = 10.0 Hz \(the step '
                                             r'rate is 50 Hz.*noise.latency = 0.1 s, '
                                             r'noise.dropout = 0.1 cannot be served'):
        check_lockstep(GNSS, STEP)


def test_simconfig_refuses_fixes_older_than_the_odometry_timeout() -> None:
    gate = PlausibilityParams(jump_tolerance=4.0)
    with pytest.raises(ParameterError, match=r'noise.latency \+ 1 / noise.rate = 0.3 \+ 0.2 s '
                                             r'must be < sim.odom_timeout = 0.5 s'):
        SimConfig.stack_twin(noise=NoiseParams(rate=5.0, latency=0.3), plausibility=gate)
    with pytest.raises(ParameterError, match=r'noise.rate = 40.0 Hz: its period'):
        SimConfig.stack_twin(noise=NoiseParams(rate=40.0))
    SimConfig.stack_twin(noise=GNSS, plausibility=gate)


def test_the_otter_converges_on_10_hz_late_lossy_noisy_fixes_and_repeats() -> None:
    spec = load_vessel('otter')
    base = SimConfig.stack_twin(duration=40.0, **spec.sim_changes())
    cfg = dataclasses.replace(base, noise=GNSS, plausibility=dataclasses.replace(
        base.plausibility, jump_tolerance=4.0))
    a, b = simulate(cfg), simulate(cfg)
    for f in ('x', 'y_ned', 'cross_track', 'thrust_r', 'sample_mu'):
        assert np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True), f
    path = cfg.path
    y_true = np.array([path.errors(x, y)[1] for x, y in zip(a.x, a.y_ned)])
    # commands every 20 ms, from a fix held for 5 steps (or 10 after a lost one)
    meas = a.cross_track
    changes = np.count_nonzero(np.diff(meas[a.t > 1.0]) != 0.0)
    steps = np.count_nonzero(a.t > 1.0) - 1
    assert 0.6 * steps / 5 < changes < 1.05 * steps / 5
    # the autopilot holds the fix (no prediction): its commands move at the fixes, and
    # between them only with Delta
    assert np.count_nonzero(np.diff(a.thrust_r[a.t > 1.0]) != 0.0) >= changes
    # from 4 m to a steady band far below the 0.5-m position noise
    steady = np.abs(y_true[a.t >= 25.0])
    assert steady.max() < 0.3
    assert abs(y_true[0]) == pytest.approx(4.0)
    # no fix before the first one is delivered (0.1 s late): zero commands until then
    assert np.isnan(meas[a.t < 0.1]).all() and not np.isnan(meas[a.t >= 0.1]).any()
    assert (a.thrust_u[a.t < 0.1] == 0.0).all()


def test_the_twin_carries_every_navigation_parameter(tmp_path) -> None:
    import yaml

    from los_mpc_guidance.tools.stack_bench import default_config
    from los_mpc_guidance.tools.twin import twin_config
    nav = {'position_std': 0.5, 'heading_std': 0.01, 'seed': 4, 'u_std': 0.05, 'v_std': 0.04,
           'r_std': 0.003, 'rate': 10.0, 'latency': 0.1, 'dropout': 0.05}
    f = tmp_path / 'nav.yaml'
    f.write_text(yaml.safe_dump({
        '/**': {'ros__parameters': {'plausibility': {'jump_tolerance': 4.0}}},
        'vessel_plant': {'ros__parameters': {'noise': nav}}}))
    cfg = twin_config([default_config(), f], 10.0)
    assert cfg.noise == NoiseParams(**nav)
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump({
        'vessel_plant': {'ros__parameters': {'noise': {'rate': 5.0, 'latency': 0.35}}}}))
    with pytest.raises(ParameterError, match=r'must be < sim.odom_timeout = 0.5 s'):
        twin_config([default_config(), bad], 10.0)
