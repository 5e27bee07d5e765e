"""The compiled engine (``simulate(cfg, engine='compiled')``, issue 12) against the reference.

Both engines compose the same laws (:mod:`los_mpc_guidance.core.laws`; their float and
symbolic evaluations are compared in test_laws.py). Layers: the buffered MPC against LosMpc on
single solves; whole runs of both engines on the paper experiment and other configurations
(routes, ILOS, currents, model mismatch, paper-faithful, constant Delta, the stack twin;
tolerances below); the paper's figures and the golden trace with the compiled engine; what it does not
run raises ValueError. No timing here: the
speed is measured by ``los_mpc_benchmark --engines``.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from los_mpc_guidance.core import fast_engine
from los_mpc_guidance.core.guidance import GuidanceParams, StraightPath, los_error
from los_mpc_guidance.core.model import VesselModel, VesselParams
from los_mpc_guidance.core.mpc import LosMpc, MpcParams, MpcState
from los_mpc_guidance.core.plausibility import PlausibilityParams
from los_mpc_guidance.core.route import Route, RouteParams
from los_mpc_guidance.core.simulation import SimConfig, SimResult, simulate
from los_mpc_guidance.errors import InputError

GOLDEN = Path(__file__).resolve().parents[1] / 'data' / 'golden_paper_mpc.csv'

#: the engines' agreement (README, "Compiled engine"): the loop's arithmetic is the same up to
#: rounding; an SQP iterate that converges a hair differently moves mu by ~1e-6
TOL = {'cross_track': 1e-6, 'x': 1e-6, 'y_ned': 1e-6, 'psi': 1e-6, 'u': 1e-8, 'v': 1e-6,
       'r': 1e-6, 'delta': 1e-4, 'mu': 1e-4, 'thrust_u': 1e-4, 'thrust_r': 1e-3}
SAMPLE_MU_TOL = 1e-4


def _differences(a: SimResult, b: SimResult) -> dict[str, float]:
    assert a.t.shape == b.t.shape
    assert np.array_equal(a.t, b.t)
    return {k: float(np.max(np.abs(getattr(a, k) - getattr(b, k)))) for k in TOL}


def assert_engines_agree(ref: SimResult, comp: SimResult) -> None:
    diff = _differences(ref, comp)
    over = {k: v for k, v in diff.items() if not v <= TOL[k]}
    assert not over, f'the engines differ beyond the tolerances: {over}'
    np.testing.assert_array_equal(ref.sample_t, comp.sample_t)
    if ref.sample_mu.size:
        assert float(np.max(np.abs(ref.sample_mu - comp.sample_mu))) <= SAMPLE_MU_TOL
    assert ref.violations_at_samples == comp.violations_at_samples
    assert ref.violations_at_steps == comp.violations_at_steps
    assert len(comp.mpc_results) == len(ref.mpc_results)


def assert_mu_admissible(r: SimResult) -> None:
    """Every sample's mu passes check_mu at the recorded (e, Delta) of its tick, and lies in
    [alpha lambda1, alpha lambda2] (12)."""
    cfg = r.config
    st = LosMpc(VesselModel(cfg.vessel), cfg.guidance, cfg.stability, cfg.mpc).stability
    h = cfg.control_period
    for t, mu, l1, l2 in zip(r.sample_t, r.sample_mu, r.sample_lambda1, r.sample_lambda2):
        k = int(round(t / h))
        e = los_error(r.cross_track[k], r.y_int[k], cfg.guidance)  # y in LOS mode
        assert st.check_mu(e, r.delta[k], mu, cfg.mpc.sample_time), t
        alpha = cfg.stability.alpha
        assert alpha * l1 - 1e-9 <= mu <= alpha * l2 + 1e-9, t
    assert r.violations_at_samples == 0


@pytest.fixture(scope='module')
def paper() -> dict[str, SimResult]:
    cfg = SimConfig()
    return {'reference': simulate(cfg), 'compiled': simulate(cfg, engine='compiled')}


# --- layer 1: the MPC alone, native code -------------------------------------------------------
@pytest.mark.parametrize('state', [
    MpcState(4.0, 0.0, 0.2, 0.0, 0.0, 6.0, 0.0),
    MpcState(-2.0, 0.4, 0.19, 0.01, -0.02, 3.2, 0.0),
    MpcState(0.3, -0.1, 0.2, 0.0, 0.01, 5.5, 0.3),
])
def test_buffered_mpc_solves_as_the_reference_mpc(state: MpcState) -> None:
    model = VesselModel()
    cfg = SimConfig()
    ref = LosMpc(model, cfg.guidance, cfg.stability, cfg.mpc)
    fast = fast_engine.BufferedLosMpc(model, cfg.guidance, cfg.stability, cfg.mpc)
    for _ in range(3):  # warm starts too
        a, b = ref.solve(state), fast.solve(state)
        assert b.status == a.status and b.iterations == a.iterations
        assert b.mu == pytest.approx(a.mu, abs=1e-9)
        np.testing.assert_allclose(b.mu_sequence, a.mu_sequence, rtol=0.0, atol=1e-8)
        assert b.cost == pytest.approx(a.cost, rel=1e-9)
        assert ref.stability.check_mu(state.cross_track, state.delta, b.mu, 1.0)


def test_native_code_gives_the_virtual_machines_numbers() -> None:
    """The engine's functions compiled to C (fast_engine.native) against CasADi's virtual
    machine on the same inputs: equal to the bit (the same operations in the same order)."""
    cfg = SimConfig()
    model = VesselModel()
    mpc = LosMpc(model, cfg.guidance, cfg.stability, cfg.mpc)
    step = fast_engine._step_function(1, 'euler', False, True, True, True).mapaccum('acc', 50)
    par = fast_engine._parameters(cfg, model, model, mpc.stability)
    rng = np.random.default_rng(3)
    cases = [(step, [np.array([1.0, 2.0, 0.3, 0.21, 0.01, 0.02, 5.0, 0.1, 2.0]),
                     np.full(50, 0.005), np.full(50, 0.4), np.tile(par, 50)]),
             (fast_engine._dense(mpc._f_jac),
              [rng.uniform(-0.5, 0.5, 13), np.array(mpc.cascade_of(
                  MpcState(2.0, 0.1, 0.2, 0.0, 0.01, 5.0, 0.0)) + [0.0])])]
    for f, args in cases:
        g = fast_engine.native(f)
        # never a skip: a C compiler is part of the set-up (this machine, CI), and without one
        # the native path would go untested without a word
        status = fast_engine.native_status[f.name()]
        if status != 'native':
            pytest.fail(f'{f.name()} was not compiled to native code: {status}; the native '
                        'path is untested (install a C compiler: cc, or set $CC)')
        vm, nat = fast_engine._Buffered(f), fast_engine._Buffered(g)
        for b in (vm, nat):
            for i, a in enumerate(args):
                b.args[i][:] = a
            b()
        for a, b in zip(vm.res, nat.res):
            np.testing.assert_array_equal(a, b)


# --- layer 2: whole runs -----------------------------------------------------------------------
def test_paper_experiment_engines_agree(paper: dict[str, SimResult]) -> None:
    assert_engines_agree(paper['reference'], paper['compiled'])
    assert paper['compiled'].sample_status == paper['reference'].sample_status


def test_paper_experiment_compiled_mu_admissible_and_no_violations(
        paper: dict[str, SimResult]) -> None:
    r = paper['compiled']
    assert len(r.sample_t) == 100
    assert_mu_admissible(r)
    assert r.violations_at_steps == 0
    assert r.sample_status.count('fallback_zero') == 0


def test_paper_figures_hold_with_the_compiled_engine(paper: dict[str, SimResult]) -> None:
    """The figures of the paper experiment (README: settled at 57.91 s, overshoot 0.039 m,
    IAE 89.787 m s, Delta in 3.200..6.253 m) and the golden trace's tolerances."""
    r = paper['compiled']
    m = r.metrics()
    ref = paper['reference'].metrics()
    assert m['settling_time_0.05_s'] == pytest.approx(57.91, abs=0.01)
    assert m['settling_time_0.05_s'] == ref['settling_time_0.05_s']
    assert m['overshoot_m'] == pytest.approx(0.0385, abs=5e-4)
    assert m['iae_m_s'] == pytest.approx(89.787, abs=1e-2)
    assert m['delta_min_m'] == pytest.approx(3.2, abs=1e-6)
    assert 6.2 < m['delta_max_m'] < 6.3
    assert r.delta[int(5 / 0.005)] == pytest.approx(3.2, abs=1e-6)
    assert r.delta[-1] == pytest.approx(3.2, abs=1e-3)
    with GOLDEN.open() as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        i = int(round(float(row['t_s']) / r.config.dt))
        assert r.cross_track[i] == pytest.approx(float(row['y_m']), abs=5e-3), row['t_s']
        assert r.delta[i] == pytest.approx(float(row['delta_m']), abs=5e-2), row['t_s']


CONFIGS = {
    'start_grid': SimConfig(duration=40.0, dt=0.02, y0=-20.0, psi_rel0=math.radians(170.0),
                            path=StraightPath(3.0, -7.0, -2.5)),
    'mismatch_current': SimConfig(
        duration=40.0, dt=0.01,
        plant_vessel=VesselParams(d11=0.72 * 1.3, d22=2.8359539 * 1.3, d33=1.9 * 1.3),
        current_ned=(0.0, 0.02)),
    'control_50hz_rk4': SimConfig(duration=30.0, control_rate=50.0, plant_integrator='rk4',
                                  y0=-6.0, v0=0.02, r0=-0.05),
    'paper_faithful': SimConfig(duration=70.0, clamp_per_step=False),
    'constant_3': SimConfig(duration=60.0, delta_mode='constant', delta0=3.0),
    'constant_6_50hz': SimConfig(duration=30.0, delta_mode='constant', delta0=6.0,
                                 control_rate=50.0),
    'duration_not_a_whole_sample': SimConfig(duration=12.5, y0=1.0),
    'ilos_cross_current': SimConfig(duration=60.0, guidance=GuidanceParams(mode='ilos'),
                                    current_ned=(0.0, 0.03), path=StraightPath(1.0, -2.0, 0.7)),
    'ilos_mismatch_paper_faithful': SimConfig(
        duration=40.0, guidance=GuidanceParams(mode='ilos', ilos_gain=0.08),
        plant_vessel=VesselParams(d11=0.9, d22=3.1), clamp_per_step=False,
        current_ned=(-0.01, 0.02)),
    'ilos_constant_50hz': SimConfig(duration=30.0, delta_mode='constant', delta0=5.0,
                                    control_rate=50.0, guidance=GuidanceParams(mode='ilos'),
                                    current_ned=(0.02, 0.0)),
    'route_ilos_current_stop': SimConfig(
        duration=130.0, dt=0.02, control_rate=50.0, route=Route(
            ((0.0, 0.0), (12.0, 0.0), (12.0, 12.0)),
            RouteParams(switch_distance=2.0, end_of_route='stop')), y0=-1.0,
        guidance=GuidanceParams(mode='ilos'), current_ned=(0.01, 0.02)),
    'route_constant_hold_course': SimConfig(
        duration=120.0, dt=0.02, delta_mode='constant', delta0=4.0,
        route=Route(((0.0, 0.0), (12.0, 0.0), (0.0, 9.0)), RouteParams(switch_distance=2.5))),
    'stack_twin': SimConfig.stack_twin(duration=30.0, y0=-3.0, psi_rel0=2.5),
    'stack_twin_ilos_current': SimConfig.stack_twin(
        duration=30.0, guidance=GuidanceParams(mode='ilos'), current_ned=(0.0, 0.02),
        path=StraightPath(0.0, 0.0, -2.0)),
}


@pytest.mark.parametrize('name', sorted(CONFIGS))
def test_engines_agree_on_other_configurations(name: str) -> None:
    cfg = CONFIGS[name]
    ref, comp = simulate(cfg), simulate(cfg, engine='compiled')
    assert_engines_agree(ref, comp)
    # the ILOS integral state, where there is one, as the reference's
    assert float(np.max(np.abs(ref.y_int - comp.y_int))) <= TOL['cross_track']
    if cfg.guidance.mode == 'ilos':
        assert float(np.max(np.abs(comp.y_int))) > 1.0  # it did integrate
    # a route's legs, switches and end as the reference's
    np.testing.assert_array_equal(ref.leg, comp.leg)
    np.testing.assert_array_equal(ref.switch_t, comp.switch_t)
    np.testing.assert_array_equal(ref.sample_switch, comp.sample_switch)
    assert ref.route_end_t == comp.route_end_t or (math.isnan(ref.route_end_t)
                                                   and math.isnan(comp.route_end_t))
    if cfg.route is not None:
        assert comp.switch_t.size == 1 and math.isfinite(comp.route_end_t)
        if cfg.route.params.end_of_route == 'stop':  # zero commands after the end
            after = comp.t >= comp.route_end_t
            assert np.all(comp.thrust_u[after] == 0.0) and np.all(comp.mu[after] == 0.0)
    if cfg.delta_mode == 'mpc':
        assert_mu_admissible(comp)
        if cfg.clamp_per_step:
            assert comp.violations_at_steps == 0
        else:  # the paper-faithful mode leaves the set between samples, in both engines
            assert comp.violations_at_steps > 0
    else:
        assert comp.violations_at_steps is None and comp.sample_t.size == 0
        assert np.all(comp.delta == cfg.delta0)


def test_the_agreement_check_can_fail(paper: dict[str, SimResult]) -> None:
    """A run from a start 1 mm away is outside the tolerances: they are not vacuous."""
    other = simulate(SimConfig(y0=4.001, duration=100.0), engine='compiled')
    with pytest.raises(AssertionError, match='differ beyond the tolerances'):
        assert_engines_agree(paper['reference'], other)


def test_a_prebuilt_buffered_mpc_is_reused_and_reset() -> None:
    cfg = SimConfig(duration=10.0)
    mpc = fast_engine.BufferedLosMpc(VesselModel(cfg.vessel), cfg.guidance, cfg.stability,
                                     cfg.mpc)
    a = simulate(cfg, engine='compiled', mpc=mpc)
    # the warm start and the QP's hot start of the runs before are forgotten: every run equals
    # the first, to the bit (the reference's LosMpc, reused, would differ by ~1e-16 from its
    # third run on, qpOASES hot-starting from the previous run's last QP)
    for _ in range(3):
        b = simulate(cfg, engine='compiled', mpc=mpc)
        np.testing.assert_array_equal(a.cross_track, b.cross_track)
        np.testing.assert_array_equal(a.sample_mu, b.sample_mu)
    c = simulate(cfg, engine='compiled')  # the engine's cached solver
    np.testing.assert_array_equal(a.sample_mu, c.sample_mu)


def test_the_plausibility_gate_raises_the_reference_error() -> None:
    """Odometry beyond plausibility.max_position (the vessel sails out of a 5-m box at about
    25 s): both engines raise the gate's InputError, with the same message."""
    cfg = SimConfig(duration=40.0, plausibility=PlausibilityParams(max_position=5.0))
    with pytest.raises(InputError) as ref:
        simulate(cfg)
    with pytest.raises(InputError) as comp:
        simulate(cfg, engine='compiled')
    assert 'implausible odometry (position)' in str(ref.value)
    assert str(comp.value) == str(ref.value)


@pytest.mark.parametrize('changes, option', [
    ({'mu_timeout': 0.5}, 'mu_timeout'),
    ({'mu_timeout': 1.0}, 'mu_timeout'),
    ({'mpc': MpcParams(qp_solver='osqp')}, 'qp_solver'),
])
def test_unsupported_options_raise_value_error_naming_them(changes: dict[str, object],
                                                            option: str) -> None:
    cfg = replace(SimConfig(duration=2.0), **changes)
    with pytest.raises(ValueError, match=option):
        simulate(cfg, engine='compiled')
    simulate(cfg)  # the reference runs it


def test_a_plain_mpc_or_an_unknown_engine_is_refused() -> None:
    cfg = SimConfig(duration=2.0)
    plain = LosMpc(VesselModel(cfg.vessel), cfg.guidance, cfg.stability, cfg.mpc)
    with pytest.raises(ValueError, match='BufferedLosMpc'):
        simulate(cfg, engine='compiled', mpc=plain)
    fast = fast_engine.BufferedLosMpc(VesselModel(cfg.vessel), cfg.guidance, cfg.stability,
                                      cfg.mpc)
    with pytest.raises(ValueError, match="delta_mode = 'constant'"):
        simulate(replace(cfg, delta_mode='constant'), engine='compiled', mpc=fast)
    with pytest.raises(ValueError, match="engine = 'fast' must be one of"):
        simulate(cfg, engine='fast')


def test_engine_times_are_filled_when_asked() -> None:
    """The benchmark's breakdown (no timing asserted: only that the parts add up)."""
    times = fast_engine.EngineTimes()
    r = fast_engine.simulate_compiled(SimConfig(duration=5.0), times=times)
    assert times.mpc_s > 0.0 and times.steps_s > 0.0
    assert times.mpc_s + times.steps_s <= times.total_s == r.wall_time_s


def test_progress_is_reported_to_the_end() -> None:
    seen: list[tuple[float, float]] = []
    simulate(SimConfig(duration=3.5), progress=lambda t, d: seen.append((t, d)),
             engine='compiled')
    assert seen[0] == (0.0, 3.5) and seen[-1] == (3.5, 3.5)
    assert [t for t, _ in seen] == sorted(t for t, _ in seen)


def test_benchmark_prints_both_engines_and_keeps_its_default_output(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """A smoke run of los_mpc_benchmark (figures printed, nothing about them asserted)."""
    from los_mpc_guidance.tools import benchmark
    assert benchmark.main(['--engines', '--repeat', '1', '--duration', '3',
                           '--json', str(tmp_path / 'e.json')]) == 0
    out = capsys.readouterr().out
    assert 'reference' in out and 'compiled' in out and 'speed-up' in out
    assert set(json.loads((tmp_path / 'e.json').read_text())['engines']) == {
        'reference', 'compiled'}
    assert benchmark.main(['--only', 'default', '--repeat', '1', '--duration', '3']) == 0
    assert 'default (exp. RK4 0.5 s, qpOASES)' in capsys.readouterr().out
    with pytest.raises(SystemExit):
        benchmark.main(['--throughput', '2'])  # needs --engines
