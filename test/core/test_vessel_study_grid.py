"""los_mpc_vessel_study's grid: navigation levels, currents across the path, the settle time
and overshoot of the true y; unknown levels and bad currents refused naming the option."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from los_mpc_guidance.errors import GuidanceError
from los_mpc_guidance.tools import vessel_study


def test_levels_are_the_navigation_asked() -> None:
    assert not vessel_study.level_noise('none', 0.5, 1.0, 3).enabled
    n = vessel_study.level_noise('noise', 0.5, 1.0, 3)
    assert (n.position_std, n.seed, n.timed, n.velocity_noisy) == (0.5, 3, False, False)
    g = vessel_study.level_noise('gnss', 0.5, 1.0, 3)
    assert (g.rate, g.latency, g.dropout, g.u_std) == (10.0, 0.1, 0.05, 0.05)
    assert math.isclose(g.heading_std, math.radians(1.0))
    with pytest.raises(GuidanceError, match=r"--levels: unknown level 'rtk' \(known: none, "
                                            r'noise, gnss\)'):
        vessel_study.level_noise('rtk', 0.5, 1.0, 3)


def test_the_current_is_a_fraction_of_u_d_across_the_path() -> None:
    noise = vessel_study.level_noise('gnss', 0.5, 1.0, 1)
    cfg = vessel_study.study_config('otter', 'mpc', noise, 20.0, 0.25)
    course = cfg.path.course
    cn, ce = cfg.current_ned
    assert math.hypot(cn, ce) == pytest.approx(0.25 * 1.5)
    # across the path, to starboard: along-track component 0, cross-track positive
    assert cn * math.cos(course) + ce * math.sin(course) == pytest.approx(0.0, abs=1e-12)
    assert -cn * math.sin(course) + ce * math.cos(course) > 0.0
    assert vessel_study.study_config('otter', 'mpc', noise, 20.0).current_ned is None
    with pytest.raises(GuidanceError, match=r'--currents: -0.1 must be a fraction of u_d >= 0'):
        vessel_study.study_config('otter', 'mpc', noise, 20.0, -0.1)


def test_settle_time_and_overshoot_of_a_trace() -> None:
    t = np.arange(6.0)
    y = np.array([4.0, 1.0, -0.3, 0.05, -0.02, 0.01])
    assert vessel_study.settle_time(t, y, 0.1) == 3.0
    assert vessel_study.settle_time(t, y, 0.01) is None  # |y(5)| = 0.01 is not below 0.01
    assert vessel_study.settle_time(t, 0.01 * y, 1.0) == 0.0
    assert vessel_study.overshoot(y) == pytest.approx(0.3)
    assert vessel_study.overshoot(np.array([4.0, 2.0, 1.0])) == 0.0


def test_the_grid_runs_levels_by_currents(tmp_path: Path, capsys) -> None:
    out = tmp_path / 'study'
    assert vessel_study.main(['--out', str(out), '--vessels', 'otter', '--levels', 'none',
                              'gnss', '--currents', '0', '0.25', '--seeds', '1',
                              '--duration', '4', '--steady-from', '2']) == 0
    text = capsys.readouterr().out
    assert '| otter | mpc | gnss | 0.25 u_d |' in text and '| otter | constant | none | 0 u_d |' \
        in text
    doc = json.loads((out / 'study.json').read_text())
    keys = [(r['level'], r['current_fraction'], r['method']) for r in doc['rows']]
    assert keys == [(lv, c, m) for lv in ('none', 'gnss') for c in (0.0, 0.25)
                    for m in ('mpc', 'constant')]
    assert doc['levels']['gnss']['rate'] == 10.0 and doc['currents_fraction_u_d'] == [0.0, 0.25]
    # 4 s from 4 m: nothing has settled, and the gnss measurement is off the true y
    assert all(r['settle_s'] is None for r in doc['rows'])
    gnss = [r for r in doc['rows'] if r['level'] == 'gnss']
    assert all(abs(r['rms_y_measured_m'] - r['rms_y_m']) > 1e-3 for r in gnss)
    assert (out / 'vessel_noise.png').stat().st_size > 10_000
    assert vessel_study.main(['--out', str(tmp_path / 'b'), '--levels', 'rtk']) == 2
    assert 'unknown level' in capsys.readouterr().err
    assert vessel_study.main(['--out', str(tmp_path / 'c'), '--settle-band', '0']) == 2
    assert '--settle-band = 0.0 must be > 0 m' in capsys.readouterr().err
