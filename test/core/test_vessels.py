"""Vessel model files (core/vessels.py, config/vessels/): loading, refusals, the Otter's loop."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from los_mpc_guidance.core.guidance import GuidanceParams
from los_mpc_guidance.core.model import VesselModel, VesselParams
from los_mpc_guidance.core.mpc import MpcParams
from los_mpc_guidance.core.simulation import SimConfig, simulate
from los_mpc_guidance.core.stability import StabilityParams
from los_mpc_guidance.core.vessels import load_vessel, vessel_names
from los_mpc_guidance.errors import ParameterError

VESSELS = Path(__file__).resolve().parents[2] / 'config' / 'vessels'
GUIDANCE_YAML = Path(__file__).resolve().parents[2] / 'config' / 'guidance.yaml'


def _write(tmp_path: Path, doc: dict, name: str = 'bad.yaml') -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(doc))
    return p


def _otter_doc() -> dict:
    return yaml.safe_load((VESSELS / 'otter.yaml').read_text())


def test_both_files_are_found_and_load() -> None:
    assert {'cybership2', 'otter'} <= set(vessel_names())
    for name in ('cybership2', 'otter'):
        spec = load_vessel(name)
        assert spec.name == name
        assert spec.path.name == f'{name}.yaml'
        # Theorem 1's bound computed from the model at u_d, and respected
        m = VesselModel(spec.params)
        assert spec.bound == pytest.approx(2.0 * m.X_d(spec.u_d) / m.Y_d(spec.u_d), rel=1e-12)
        assert spec.bound < spec.delta1 < spec.delta2
        assert spec.delta1 <= spec.delta0 <= spec.delta2
        # every number has a source
        for f in dataclasses.fields(VesselParams):
            assert spec.sources[f'model.{f.name}'].strip()
        for key in ('guidance.u_d', 'stability.delta1', 'stability.delta2'):
            assert spec.sources[key].strip()


def test_cybership2_file_is_exactly_todays_defaults() -> None:
    spec = load_vessel('cybership2')
    assert spec.params == VesselParams()
    assert spec.guidance == GuidanceParams()
    assert spec.stability == StabilityParams()
    assert spec.mpc_params() == MpcParams()
    assert spec.delta0 == SimConfig().delta0
    assert spec.x_u == pytest.approx(-0.144, abs=5e-7)
    assert spec.y_u == pytest.approx(-0.093, abs=5e-7)
    assert spec.bound == pytest.approx(3.0968, abs=5e-5)
    # and config/guidance.yaml's shared block (what the stack runs) says the same
    shared = yaml.safe_load(GUIDANCE_YAML.read_text())['/**']['ros__parameters']
    for name, value in spec.ros_parameters().items():
        section, _, key = name.partition('.')
        if section in shared and key in shared[section]:
            assert shared[section][key] == value, name


def test_otter_file_numbers() -> None:
    """The Otter's 3-DOF numbers (Fossen's otter.py) and what follows from them."""
    spec = load_vessel('otter')
    p = spec.params
    assert (p.m11, p.m22, p.m23, p.m33) == pytest.approx((85.5, 162.5, 12.25, 42.65145))
    assert p.d11 == pytest.approx(24.4 * 9.81 / (6 * 0.5144))
    assert (p.d22, p.d33) == (p.m22, p.m33)  # time constants of 1 s in sway and yaw
    assert (p.d23, p.d32, p.y_delta, p.n_delta) == (0.0, 0.0, 0.0, 1.0)
    assert p.max_thrust_u == pytest.approx(24.4 * 9.81, rel=1e-6)
    assert p.max_thrust_r == pytest.approx(0.395 * (0.5 * 24.4 + 0.5 * 13.6) * 9.81, rel=1e-6)
    assert p.is_dissipative()
    assert np.all(np.linalg.eigvalsh(p.mass_matrix()) > 0.0)
    m = spec.model()
    # no rudder sway force: the shift only undoes the CG's sway-yaw coupling, eps = m23/m22
    assert m.eps == pytest.approx(p.m23 / p.m22, rel=1e-12)
    assert np.abs(m.G[1]).max() < 1e-15
    assert spec.u_d == 1.5
    assert spec.x_u == pytest.approx(-0.713846, abs=1e-6)
    assert spec.y_u == pytest.approx(-1.0, abs=1e-12)
    assert spec.bound == pytest.approx(1.427692, abs=1e-6)
    # delta1 stays above the bound at any speed the surge limit allows
    u_max = p.max_thrust_u / p.d11
    assert u_max == pytest.approx(6 * 0.5144)
    assert spec.delta1 > 2.0 * m.X_d(u_max) / m.Y_d(u_max)


@pytest.mark.parametrize('edit, match', [
    (lambda d: d['stability'].__setitem__('delta1', {'value': 1.4, 'source': 'x'}),
     r'stability\.delta1 = 1\.4 breaks Theorem 1: Delta1 must exceed 2 X_d / Y_d = 1\.4277'),
    (lambda d: d['stability'].__setitem__('delta2', {'value': 3.0, 'source': 'x'}),
     r'stability\.delta2 = 3\.0 breaks Theorem 1: Delta2 must exceed Delta1'),
    (lambda d: d['model'].__setitem__('d99', {'value': 1.0, 'source': 'x'}),
     r'unknown key model\.d99'),
    (lambda d: d.__setitem__('vesel', 1), r'unknown key vesel'),
    (lambda d: d['model']['d22'].__setitem__('sorce', 'x'), r'unknown key model\.d22\.sorce'),
    (lambda d: d['model']['d22'].__setitem__('value', float('nan')),
     r'model\.d22 = nan must be a finite number'),
    (lambda d: d['guidance']['u_d'].__setitem__('value', float('inf')),
     r'guidance\.u_d = inf must be a finite number'),
    (lambda d: d['model'].__setitem__('m33', 1.0), r'model\.m33 must be a mapping .*source'),
    (lambda d: d['model']['m33'].pop('source'), r'model\.m33\.source is missing'),
    (lambda d: d['model'].pop('d11'), r'model\.d11 is missing'),
    (lambda d: d['model']['m23'].__setitem__('value', 100.0), r'positive definite'),
    (lambda d: d['guidance']['u_d'].__setitem__('value', 3.5),
     r'u_d = 3\.5 m/s needs the steady surge force .* above model\.max_thrust_u'),
    (lambda d: d['stability']['delta0'].__setitem__('value', 20.0),
     r'stability\.delta0 = 20\.0 breaks \(11\)'),
    (lambda d: d['model']['d22'].__setitem__('value', -400.0), r'Assumption 1 needs Y\(u_d\) < 0'),
])
def test_a_bad_file_is_refused_naming_the_rule(tmp_path: Path, edit, match: str) -> None:
    doc = _otter_doc()
    edit(doc)
    path = _write(tmp_path, doc)
    with pytest.raises(ParameterError, match=match) as err:
        load_vessel(path)
    assert str(path) in str(err.value)


def test_a_yaml_nan_is_refused(tmp_path: Path) -> None:
    """``.nan`` as written in a file (not via safe_dump)."""
    text = (VESSELS / 'otter.yaml').read_text().replace(
        'd33: {value: 42.65145,', 'd33: {value: .nan,')
    assert '.nan' in text
    p = tmp_path / 'nan.yaml'
    p.write_text(text)
    with pytest.raises(ParameterError, match=r'model\.d33 = nan must be a finite number'):
        load_vessel(p)


def test_an_unknown_name_is_refused_with_the_names_known() -> None:
    with pytest.raises(ParameterError, match=r"unknown vessel 'titanic'.*otter"):
        load_vessel('titanic')


def test_the_otter_converges_headless() -> None:
    """The Otter from its file, 4 m (two hull lengths) off the path: the MPC run settles in
    the 5-cm band well before the end, without overshoot or a violation of (11)-(12), and
    faster than the constant Delta(0) it starts from (measured: 12.6 s against 18.2 s)."""
    spec = load_vessel('otter')
    runs = {mode: simulate(SimConfig(duration=30.0, delta_mode=mode, **spec.sim_changes()))
            for mode in ('mpc', 'constant')}
    mpc, const = runs['mpc'].metrics(), runs['constant'].metrics()
    assert mpc['settling_time_0.05_s'] is not None and mpc['settling_time_0.05_s'] < 20.0
    assert const['settling_time_0.05_s'] is not None
    assert mpc['settling_time_0.05_s'] < const['settling_time_0.05_s'] - 3.0
    assert mpc['overshoot_m'] < 0.01
    assert mpc['constraint_violations_at_samples'] == 0
    assert mpc['constraint_violations_at_steps'] == 0
    r = runs['mpc']
    assert abs(r.cross_track[-1]) < 1e-3
    assert np.all(np.abs(r.u - spec.u_d) < 0.05)
    # the chosen heading gains never saturate the Otter's yaw moment
    assert np.max(np.abs(r.thrust_r)) < spec.params.max_thrust_r
    assert math.isclose(runs['constant'].delta[-1], spec.delta0)


def test_the_install_ships_the_vessel_files() -> None:
    """setup.py's data_files put config/vessels/ into share/ (what an installed tool loads)."""
    installed = (Path(__file__).resolve().parents[2] / 'install' / 'los_mpc_guidance' / 'share'
                 / 'los_mpc_guidance' / 'config' / 'vessels')
    if not installed.parent.is_dir():
        pytest.fail('no colcon install: run scripts/setup.sh (scripts/test.sh does)')
    assert sorted(p.name for p in installed.glob('*.yaml')) == \
        sorted(p.name for p in VESSELS.glob('*.yaml'))
    assert load_vessel(installed / 'otter.yaml').params == load_vessel('otter').params
