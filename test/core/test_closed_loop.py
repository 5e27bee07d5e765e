"""Closed loop (plant + autopilot + MPC): the paper's claims, convergence, golden trace."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from los_mpc_guidance.core.guidance import StraightPath
from los_mpc_guidance.core.metrics import METRIC_KEYS, trajectory_metrics
from los_mpc_guidance.core.mpc import MpcParams
from los_mpc_guidance.core.simulation import SimConfig, SimResult, simulate

GOLDEN = Path(__file__).resolve().parents[1] / 'data' / 'golden_paper_mpc.csv'


@pytest.fixture(scope='module')
def paper_runs() -> dict[str, SimResult]:
    return {
        'mpc': simulate(SimConfig()),
        'constant_3': simulate(SimConfig(delta_mode='constant', delta0=3.0)),
        'constant_6': simulate(SimConfig(delta_mode='constant', delta0=6.0)),
    }


def test_mpc_settles_before_delta_6_and_overshoots_less_than_delta_3(
        paper_runs: dict[str, SimResult]) -> None:
    m = {k: r.metrics() for k, r in paper_runs.items()}
    assert set(m['mpc']) == set(METRIC_KEYS)
    assert m['mpc']['settling_time_0.05_s'] < m['constant_6']['settling_time_0.05_s'] - 10.0
    assert m['mpc']['overshoot_m'] < 0.5 * m['constant_3']['overshoot_m']
    # Fig. 3: Delta drops to Delta1 while far away, rises to damp the approach, drops again
    d = paper_runs['mpc']
    assert d.delta[int(5 / 0.005)] == pytest.approx(3.2, abs=1e-6)
    assert 5.0 < m['mpc']['delta_max_m'] < 7.5
    assert d.delta[-1] == pytest.approx(3.2, abs=1e-3)
    assert m['mpc']['constraint_violations_at_samples'] == 0
    assert m['mpc']['constraint_violations_at_steps'] == 0


def test_every_applied_mu_is_admissible_at_its_sample(paper_runs: dict[str, SimResult]) -> None:
    r = paper_runs['mpc']
    alpha = r.config.stability.alpha
    assert len(r.sample_t) == 100
    assert np.all(r.sample_mu >= alpha * r.sample_lambda1 - 1e-9)
    assert np.all(r.sample_mu <= alpha * r.sample_lambda2 + 1e-9)
    assert r.sample_status.count('fallback_zero') == 0


def test_paper_faithful_mode_leaves_the_set_between_samples() -> None:
    """The paper checks (12) at the samples only; holding mu for 1 s then leaves the
    admissible interval at some control steps. The default clamps every step."""
    faithful = simulate(SimConfig(duration=70.0, clamp_per_step=False))
    assert faithful.violations_at_samples == 0
    assert faithful.violations_at_steps > 0
    clamped = simulate(SimConfig(duration=70.0))
    assert clamped.violations_at_steps == 0


def test_golden_trace_regression(paper_runs: dict[str, SimResult]) -> None:
    r = paper_runs['mpc']
    with GOLDEN.open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 101
    for row in rows:
        i = int(round(float(row['t_s']) / r.config.dt))
        assert r.cross_track[i] == pytest.approx(float(row['y_m']), abs=5e-3), row['t_s']
        assert r.delta[i] == pytest.approx(float(row['delta_m']), abs=5e-2), row['t_s']


START_GRID = [
    # (y0 [m], relative heading [deg], path course [rad])
    (100.0, 0.0, 0.0),
    (-100.0, 90.0, 1.0),
    (-20.0, 170.0, -2.5),
    (20.0, -170.0, 2.0),
    (5.0, -90.0, math.pi),
    (-3.0, 45.0, -1.2),
]


@pytest.mark.parametrize('y0, heading_deg, course', START_GRID)
def test_converges_from_a_grid_of_starts(y0: float, heading_deg: float, course: float) -> None:
    duration = 3.0 * abs(y0) / 0.2 + 200.0
    cfg = SimConfig(duration=duration, dt=0.02, y0=y0, psi_rel0=math.radians(heading_deg),
                    path=StraightPath(3.0, -7.0, course), mpc=MpcParams())
    # the compiled engine: the same closed loop (equal to the reference loop to the bit on the
    # configurations of test_fast_engine.py), and runs of up to 1700 s take a tenth of the time
    r = simulate(cfg, engine='compiled')
    assert abs(r.cross_track[-1]) < 0.05
    m = trajectory_metrics(r.t, r.cross_track)
    assert m['settling_time_0.05_s'] is not None
    # and the vessel travels along the path, aligned with it
    assert abs(math.remainder(r.psi[-1] - course, 2 * math.pi)) < 0.05
    assert r.violations_at_samples == 0 and r.violations_at_steps == 0
    assert np.all(np.isfinite(r.thrust_u)) and np.all(np.isfinite(r.thrust_r))


def test_model_mismatch_and_current_still_converge_near_the_path() -> None:
    """The plant differs from the autopilot's model (+30 % damping) and a 0.02 m/s cross
    current pushes it: the guidance stays stable and ends within a small band."""
    from los_mpc_guidance.core.model import VesselParams
    plant = VesselParams(d11=0.72 * 1.3, d22=2.8359539 * 1.3, d33=1.9 * 1.3)
    r = simulate(SimConfig(duration=200.0, dt=0.01, plant_vessel=plant, current_ned=(0.0, 0.02)),
                 engine='compiled')
    assert np.all(np.isfinite(r.cross_track))
    assert abs(r.cross_track[-1]) < 0.5
    assert abs(r.cross_track[-1]) < 0.2 * abs(r.cross_track[0])
