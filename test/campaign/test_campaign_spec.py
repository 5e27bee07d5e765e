"""Campaign specs: validation before anything runs (errors name the key path), deterministic
expansion. ROS-free and fast: no scenario runs here."""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import pytest

from los_mpc_guidance.campaign.spec import check_scenarios, load_spec, parse_spec
from los_mpc_guidance.errors import SpecError
from los_mpc_guidance.tools.campaign import main

REPO = Path(__file__).resolve().parents[2]
CAMPAIGNS = REPO / 'config' / 'campaigns'

GOOD: dict[str, Any] = {
    'name': 't', 'seed': 5,
    'base': {'sim': {'duration': 10.0, 'dt': 0.01}, 'mpc': {'horizon': 10}},
    'grid': {'delta_mode': ['mpc', 'constant']},
    'random': {'n': 3, 'factors': {'y0': {'uniform': [-5.0, 5.0]},
                                   'delta0': {'uniform': [3.2, 10.0]},
                                   'mpc.horizon': {'integers': [5, 8]}}},
}


def spec_with(path: str, value: Any) -> dict[str, Any]:
    """GOOD with the key at dotted ``path`` set (``a.b.c``; a trailing ``-`` deletes)."""
    doc = copy.deepcopy(GOOD)
    keys = path.split('/')
    d = doc
    for k in keys[:-1]:
        d = d.setdefault(k, {})
    d[keys[-1]] = value
    return doc


@pytest.mark.parametrize('path, value, message', [
    ('grdi', {}, r"^<spec>: unknown key 'grdi' \(did you mean 'grid'\?\)"),
    ('base/sim/durration', 5.0, r"^base\.sim: unknown key 'durration' \(did you mean 'duration'"),
    ('base/mpc/horizon', 0, r'^base\.mpc\.horizon: mpc\.horizon = 0 must be an integer >= 1'),
    ('base/mpc/k_y', float('nan'), r'^base\.mpc\.k_y = nan: NaN'),
    ('base/vessel/d11', -1.0, r'^base\.vessel\.d11: vessel\.d11 = -1\.0 must be > 0'),
    ('random/factors/y0', {'uniform': [5.0, -5.0]}, r'^random\.factors\.y0\.uniform: the range'),
    ('random/factors/y0', {'uniform': [0.0, float('nan')]},
     r'^random\.factors\.y0\.uniform\[1\]: y0 = nan'),
    ('random/factors/y0', {'normal': [0.0, 1.0]}, r"^random\.factors\.y0: unknown key 'normal'"),
    ('random/factors/yaw', {'uniform': [0.0, 1.0]}, r"^random\.factors: unknown key 'yaw'"),
    ('random/n', 0, r'^random\.n = 0 must be a whole number >= 1'),
    ('grid/delta_mode', ['mpc', 'fixed'], r"^grid\.delta_mode\[1\]: delta_mode = 'fixed' must be"),
    ('fixed', {'y0': 1.0}, r"^random\.factors\.y0: factor 'y0' is given twice \(also at fixed\.y0"),
    ('fixed', {'mismatch.mass': -0.5}, r'^fixed\.mismatch\.mass: mismatch\.mass = -0\.5 must be > 0'),
    ('fixed', {'current_speed': -0.1}, r'^fixed\.current_speed: current_speed = -0\.1 m/s must'),
    ('engine', 'fast', r"^engine = 'fast' must be one of"),
    ('seed', -1, r'^seed = -1 must be'),
    # Theorem 1: Delta1 above 2 X_d / Y_d; the model's damping decides X_d, Y_d
    ('base/stability/delta1', 3.0, r'^base\.stability\.delta1: the model breaks Theorem 1: '
                                   r'stability\.delta1 = 3\.0 breaks Theorem 1: Delta1 must exceed'),
    ('base/vessel/d22', 2.0, r'^base\.vessel\.d22: the model breaks Theorem 1:'),
    # Delta(0) of the MPC runs in [Delta1, Delta2] (11)
    ('random/factors/delta0', {'uniform': [2.0, 9.0]}, r'^random\.factors\.delta0: Delta\(0\) = '),
    # a combination only the scenario's dataclass sees: T_s not a multiple of the substep
    ('grid/mpc.sample_time', [1.0, 0.7], r'^grid\.mpc\.sample_time: mpc\.substep = 0\.5 must '
                                        r'divide mpc\.sample_time = 0\.7.*\(scenario 5-0000'),
    # plant mismatch that leaves M indefinite
    ('fixed', {'mismatch.m33': 0.01}, r'mass matrix M must be positive definite'),
    ('random/factors/r0', {'uniform': [-20.0, 20.0]}, r'exceeds what the autopilot accepts'),
])
def test_bad_specs_name_the_key(path: str, value: Any, message: str) -> None:
    with pytest.raises(SpecError, match=message):
        parse_spec(spec_with(path, value))


def test_the_good_spec_expands_deterministically_in_pairs() -> None:
    a = parse_spec(GOOD).scenarios()
    b = parse_spec(copy.deepcopy(GOOD)).scenarios()
    assert a == b and len(a) == 6
    assert [s.id for s in a] == [f'5-{i:06d}' for i in range(6)]
    # index = sample * n_grid + grid point: 2k and 2k+1 share the initial condition
    for k in range(3):
        m, c = a[2 * k].as_dict(), a[2 * k + 1].as_dict()
        assert (m['delta_mode'], c['delta_mode']) == ('mpc', 'constant')
        assert {k2: v for k2, v in m.items() if k2 != 'delta_mode'} == \
            {k2: v for k2, v in c.items() if k2 != 'delta_mode'}
    assert all(isinstance(s.as_dict()['mpc.horizon'], int) for s in a)
    assert parse_spec(GOOD).scenarios(limit=4) == a[:4]
    # another seed, other samples
    other = parse_spec(spec_with('seed', 6)).scenarios()
    assert [s.as_dict()['y0'] for s in other] != [s.as_dict()['y0'] for s in a]


def test_a_scenario_config_carries_every_factor() -> None:
    doc = spec_with('fixed', {'current_speed': 0.05, 'current_direction': math.pi / 2,
                              'mismatch.damping': 1.2, 'u0': 0.3})
    spec = parse_spec(doc)
    sc = spec.scenarios()[0]
    cfg = spec.config(sc)
    p = sc.as_dict()
    assert cfg.y0 == p['y0'] and cfg.delta0 == p['delta0'] and cfg.u0 == 0.3
    assert cfg.mpc.horizon == p['mpc.horizon'] and cfg.duration == 10.0 and cfg.dt == 0.01
    assert cfg.current_ned == pytest.approx((0.0, 0.05), abs=1e-15)  # across the path, to +y
    assert cfg.plant_vessel is not None and cfg.plant_vessel.d22 == pytest.approx(
        1.2 * cfg.vessel.d22) and cfg.plant_vessel.m11 == cfg.vessel.m11
    # no mismatch, no current: the default SimConfig fields, so the run is the default one
    plain = parse_spec(GOOD)
    cfg0 = plain.config(plain.scenarios()[0])
    assert cfg0.plant_vessel is None and cfg0.current_ned is None


def test_the_digest_ignores_layout_but_not_values() -> None:
    a = parse_spec(GOOD)
    assert a.digest() == parse_spec(copy.deepcopy(GOOD)).digest()
    assert a.digest() != parse_spec(spec_with('seed', 6)).digest()
    assert a.digest() != a.with_engine('reference').digest()  # compiled is the default


@pytest.mark.parametrize('name', sorted(p.name for p in CAMPAIGNS.glob('*.yaml')))
def test_the_shipped_specs_are_valid(name: str) -> None:
    spec = load_spec(CAMPAIGNS / name, validate_scenarios=False)
    check_scenarios(spec, scenarios=spec.scenarios(limit=500))  # the CLI checks them all
    assert spec.n_scenarios >= 1
    if name.startswith('monte_carlo'):
        # issue 12 part 3: at least 10,000 random initial conditions, MPC and constant Delta
        assert spec.n_random >= 10_000 and spec.grid['delta_mode'] == ('mpc', 'constant')
        r = spec.random
        assert r['y0'].args == (-50.0, 50.0) and r['u0'].args == (0.0, 0.4)
        assert r['psi0'].args == pytest.approx((-math.pi, math.pi))
        assert r['delta0'].args == (3.2, 10.0)


def test_the_cli_refuses_a_bad_spec_before_anything_runs(tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: bad\nrandom:\n  n: 3\n  factors:\n    y0: {uniform: [0.0, .nan]}\n')
    out = tmp_path / 'out'
    assert main([str(bad), '--out', str(out)]) == 2
    assert 'random.factors.y0.uniform[1]: y0 = nan' in capsys.readouterr().err
    assert not out.exists()


def test_an_unknown_engine_is_refused_before_anything_runs(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = tmp_path / 's.yaml'
    spec.write_text('name: s\nengine: fast\nfixed: {y0: 1.0}\nbase: {sim: {duration: 1.0}}\n')
    assert main([str(spec), '--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err
    assert 'engine' in err and 'fast' in err and 'compiled' in err, err
    assert not (tmp_path / 'o').exists()


def test_the_compiled_engine_gives_the_reference_row() -> None:
    """The same scenarios (MPC and constant Delta, a current, mismatch) on both engines: the
    same metrics, within the engines' stated tolerances (test/core/test_fast_engine.py)."""
    from los_mpc_guidance.campaign.scenario import METRIC_KEYS, TIMING_KEYS, run_scenario
    from los_mpc_guidance.campaign.spec import parse_spec
    spec = parse_spec({
        'name': 'engines', 'seed': 3, 'base': {'sim': {'duration': 40.0, 'dt': 0.02}},
        'grid': {'delta_mode': ['mpc', 'constant']},
        'random': {'n': 2, 'factors': {'y0': {'uniform': [-5.0, 5.0]},
                                       'current_speed': {'uniform': [0.0, 0.05]},
                                       'mismatch.damping': {'uniform': [0.8, 1.2]}}}})
    for sc in spec.scenarios():
        ref = run_scenario(spec, sc, engine='reference').row
        fast = run_scenario(spec, sc, engine='compiled').row
        assert ref['status'] == fast['status'] == 'ok', (ref, fast)
        for k in (k for k in METRIC_KEYS if k not in TIMING_KEYS):  # (solve times differ)
            a, b = ref[k], fast[k]
            if isinstance(a, float) and isinstance(b, float):
                assert b == pytest.approx(a, rel=1e-6, abs=1e-6), (sc.id, k)
            else:
                assert a == b, (sc.id, k)
