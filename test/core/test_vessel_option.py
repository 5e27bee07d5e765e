"""The vessel option of every headless tool (``--vessel``): los_mpc_paper, los_mpc_route_study,
los_mpc_bag twin, los_mpc_vessel_study, and the twin of a stack started with ``vessel.file`` or
``noise.*``. Short runs: each CLI test simulates a few seconds at most."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from los_mpc_guidance.core.noise import NoiseParams
from los_mpc_guidance.core.route import load_route
from los_mpc_guidance.core.simulation import SimConfig
from los_mpc_guidance.core.vessels import load_vessel
from los_mpc_guidance.tools import bag_cli, paper_experiment, route_study, vessel_study
from los_mpc_guidance.tools.stack_bench import default_config
from los_mpc_guidance.tools.twin import twin_config
from los_mpc_guidance.tools.vessel_option import apply_vessel

REPO = Path(__file__).resolve().parents[2]
OTTER = load_vessel('otter')


@pytest.fixture
def theorem1_breaker(tmp_path: Path) -> Path:
    """The Otter's file with delta1 below Theorem 1's 2 X_d / Y_d = 1.4277 m."""
    doc = yaml.safe_load(OTTER.path.read_text())
    doc['stability']['delta1']['value'] = 1.4
    p = tmp_path / 'bad_otter.yaml'
    p.write_text(yaml.safe_dump(doc))
    return p


def test_apply_vessel_sets_model_speed_bounds_and_weight_and_keeps_the_rest() -> None:
    base = SimConfig(duration=5.0, delta0=3.0)
    assert apply_vessel(base, None) is base
    cfg = apply_vessel(base, OTTER)
    assert cfg.vessel == OTTER.params and cfg.plant_vessel is None
    assert cfg.guidance == OTTER.guidance and cfg.stability == OTTER.stability
    assert cfg.mpc.k_y == 0.45 and cfg.mpc.horizon == base.mpc.horizon
    assert cfg.plausibility is not None and cfg.plausibility.max_speed == 3.5
    assert cfg.delta0 == 3.0 and cfg.duration == 5.0  # the tool's own choices stay
    assert apply_vessel(base, OTTER, delta0=True).delta0 == OTTER.delta0


def test_twin_of_a_stack_with_vessel_file_and_noise(tmp_path: Path) -> None:
    """What run_stack.sh --vessel otter --noise writes is what the twin runs."""
    overlay = tmp_path / 'overlay.yaml'
    overlay.write_text(yaml.safe_dump({
        '/**': {'ros__parameters': {'vessel': {'file': 'otter'},
                                    'plausibility': {'jump_tolerance': 4.0}}},
        'vessel_plant': {'ros__parameters': {'initial': {'u': 1.5}, 'noise': {
            'position_std': 0.5, 'heading_std': 0.0174, 'seed': 7}}}}))
    cfg = twin_config([default_config(), overlay], 10.0)
    assert cfg.vessel == OTTER.params and cfg.plant_vessel == OTTER.params
    assert cfg.guidance.u_d == 1.5 and cfg.stability.delta1 == 4.0 and cfg.mpc.k_y == 0.45
    assert cfg.initial_ned is not None and cfg.initial_ned[3] == 1.5
    assert cfg.noise == NoiseParams(0.5, 0.0174, 7)
    assert cfg.plausibility is not None and cfg.plausibility.max_speed == 3.5
    # twin_config(vessel=...) is the same start without the overlay's vessel lines
    same = twin_config([default_config()], 10.0, vessel='otter')
    assert (same.vessel, same.guidance, same.stability, same.mpc, same.initial_ned) == \
        (cfg.vessel, cfg.guidance, cfg.stability, cfg.mpc, cfg.initial_ned)
    # and without either, config/guidance.yaml's Cybership II, no noise
    plain = twin_config([default_config()], 10.0)
    assert plain.vessel == load_vessel('cybership2').params and not plain.noise.enabled


def test_los_mpc_paper_vessel_option(tmp_path: Path, capsys) -> None:
    out = tmp_path / 'paper'
    assert paper_experiment.main(['--out', str(out), '--vessel', 'otter', '--duration', '1',
                                  '--quiet', '--engine', 'reference']) == 0
    assert 'vessel: otter' in capsys.readouterr().out
    runs = json.loads((out / 'metrics.json').read_text())['runs']
    # the MPC starts at the Otter's Delta(0) and stays in its [delta1, delta2] = [4, 12] m
    assert runs['mpc']['delta_max_m'] == 6.0 and runs['mpc']['delta_min_m'] >= 4.0
    assert runs['constant_3']['delta_min_m'] == 3.0


def test_los_mpc_paper_refuses_a_bad_vessel_with_the_rule(tmp_path: Path, capsys,
                                                          theorem1_breaker: Path) -> None:
    assert paper_experiment.main(['--out', str(tmp_path / 'p'), '--vessel',
                                  str(theorem1_breaker), '--quiet']) == 2
    assert 'breaks Theorem 1' in capsys.readouterr().err
    assert not (tmp_path / 'p').exists()


def test_route_study_vessel_option(tmp_path: Path, capsys, theorem1_breaker: Path) -> None:
    route = load_route(route_study.DEFAULT_ROUTE)
    runs = route_study.plan(route, [0.0], 90.0, ['los_mpc', 'constant_6'], None, 'otter')
    cfg = runs[0].config(route)
    assert cfg.vessel == OTTER.params and cfg.guidance.u_d == 1.5 and cfg.mpc.k_y == 0.45
    cyber = route_study.plan(route, [0.0], 90.0, ['los_mpc'], None)
    # the default duration is the route's length at the vessel's u_d (+ 120 s)
    assert runs[0].duration - 120.0 == pytest.approx((cyber[0].duration - 120.0) * 0.2 / 1.5,
                                                     abs=1.0)
    assert route_study.main(['--out', str(tmp_path / 's'), '--vessel', str(theorem1_breaker),
                             '--workers', '0']) == 2
    assert 'breaks Theorem 1' in capsys.readouterr().err


def test_bag_twin_vessel_option(capsys) -> None:
    bag = REPO / 'test' / 'data' / 'golden_bag'
    code = bag_cli.main(['twin', str(bag), '--params-file', str(default_config()),
                         '--duration', '1.0', '--vessel', 'nosuch'])
    assert code == bag_cli.EXIT_USAGE
    assert "unknown vessel 'nosuch'" in capsys.readouterr().err


def test_vessel_study_cli(tmp_path: Path, capsys, theorem1_breaker: Path) -> None:
    out = tmp_path / 'study'
    assert vessel_study.main(['--out', str(out), '--vessels', 'otter', '--seeds', '1',
                              '--duration', '3', '--steady-from', '1']) == 0
    text = capsys.readouterr().out
    assert '| otter | mpc |' in text and '| otter | constant |' in text
    doc = json.loads((out / 'study.json').read_text())
    rows = {r['method']: r for r in doc['rows']}
    assert rows['constant']['delta_min_m'] == rows['constant']['delta_max_m'] == 6.0
    assert rows['constant']['mean_abs_mu_m_s'] == 0.0
    # 0.5 m of position noise: the measured y is off the true one by about that
    assert 0.3 < rows['mpc']['rms_y_measured_m'] - 0.0 < 5.0
    assert (out / 'vessel_noise.png').stat().st_size > 10_000
    assert vessel_study.main(['--out', str(tmp_path / 'b'), '--vessels',
                              str(theorem1_breaker)]) == 2
    assert 'breaks Theorem 1' in capsys.readouterr().err
    assert vessel_study.main(['--out', str(tmp_path / 'c'), '--position-std', '-1']) == 2
    assert 'noise.position_std = -1.0 must be' in capsys.readouterr().err


def test_study_config_is_the_stack_twin_with_noise() -> None:
    noise = NoiseParams.degrees(0.5, 1.0, 2)
    cfg = vessel_study.study_config('otter', 'constant', noise, 20.0)
    assert cfg.noise == noise and cfg.delta_mode == 'constant' and cfg.delta0 == 6.0
    assert cfg.control_rate == 50.0 and cfg.wire_frames and cfg.vessel == OTTER.params
    assert cfg.plausibility is not None and cfg.plausibility.jump_tolerance == 4.0
    assert math.isclose(cfg.noise.heading_std, math.radians(1.0))
    assert np.isclose(cfg.initial_ned[3], 1.5)
