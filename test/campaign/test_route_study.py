"""The route study (issue 11, part 5): per-leg metrics on known traces, and the command on a
small route (two legs, LOS and ILOS with the MPC in a cross current): its table, its verdict,
its figures; the same rows on a dask cluster as in this process; bad arguments named (exit 2)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from los_mpc_guidance.core.metrics import leg_metrics
from los_mpc_guidance.core.route import Route, load_route
from los_mpc_guidance.tools import route_study

REPO = Path(__file__).resolve().parents[2]


def test_leg_metrics_time_each_leg_from_its_own_start() -> None:
    t = np.arange(0.0, 30.0, 0.5)
    # leg 0 until t = 10: y decays from 2 m and settles at t = 6; leg 1 from t = 10: a new
    # offset of -1 m that overshoots to +0.3 m and ends at a steady 0.02 m
    y = np.where(t < 6.0, 2.0 - t / 3.0, 0.01)
    leg = (t >= 10.0).astype(int)
    on1 = t >= 10.0
    s = t[on1] - 10.0
    y[on1] = np.where(s < 5.0, -1.0 + 0.26 * s, np.where(s < 10.0, 0.3, 0.02))
    rows = leg_metrics(t, y, leg, n_legs=3)
    a, b, c = rows
    assert a['t_start_s'] == 0.0 and a['t_end_s'] == 9.5
    assert a['settle_s'] == pytest.approx(6.0) and a['overshoot_m'] == 0.0
    assert a['steady_abs_y_m'] == pytest.approx(0.01)
    assert a['iae_m_s'] == pytest.approx(float(np.trapezoid(np.abs(y[:20]), t[:20])))
    assert b['t_start_s'] == 10.0 and b['settle_s'] == pytest.approx(10.0)  # from the leg start
    assert b['overshoot_m'] == pytest.approx(0.3)
    assert b['steady_abs_y_m'] == pytest.approx(0.02)
    assert c['leg'] == 2 and all(v is None for k, v in c.items() if k != 'leg')  # not reached
    # the last leg ends at the end of the route (hold_course follows the line beyond it)
    ended = leg_metrics(t, y, leg, n_legs=2, end_t=15.0)
    assert ended[1]['t_end_s'] == 15.0 and ended[1]['settle_s'] is None
    # a leg that is not inside the band at its end has no settle time, and its steady error
    # is what it shows at the end
    assert leg_metrics(t, np.full_like(t, 0.2), leg, 2)[1]['steady_abs_y_m'] == 0.2
    with pytest.raises(ValueError, match='same length'):
        leg_metrics(t, y[:-1], leg, 2)
    with pytest.raises(ValueError, match='steady_fraction'):
        leg_metrics(t, y, leg, 2, steady_fraction=0.0)


def _route(tmp: Path, flat: str) -> Path:
    path = tmp / 'route.yaml'
    path.write_text('/**:\n  ros__parameters:\n    route:\n'
                    f'      waypoints: [{flat}]\n      switch_distance: 3.0\n')
    return path


@pytest.fixture(scope='module')
def study(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """100 m east, then 20 m north (a 90-degree turn), in 0.05 m/s across the first leg: long
    enough for ILOS to remove the offset there from the start 4 m off (as on the survey's
    100-m transects); LOS and ILOS with the MPC (the verdict's two methods)."""
    tmp = tmp_path_factory.mktemp('study')
    route = _route(tmp, '0.0, 0.0, 100.0, 0.0, 100.0, 20.0')
    out = tmp / 'out'
    assert route_study.main(['--out', str(out), '--route', str(route), '--workers', '0',
                             '--currents', '0.05', '--methods', 'los_mpc', 'ilos_mpc',
                             '--duration', '600', '--quiet']) == 0
    return out


def test_the_study_writes_its_table_verdict_and_figures(study: Path) -> None:
    with open(study / 'legs.csv') as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 1 * 2 * 2  # currents x methods x legs
    assert {(r['method'], r['leg']) for r in rows} == {
        (m, k) for m in ('los_mpc', 'ilos_mpc') for k in ('0', '1')}
    doc = json.loads((study / 'runs.json').read_text())
    assert all(r['violations_at_samples'] == 0 and r['violations_at_steps'] == 0
               for r in doc['runs'])
    steady = {(r['method'], r['leg']): float(r['steady_abs_y_m']) for r in rows}
    # the first leg has the current across it: LOS keeps an offset, ILOS removes it
    assert steady[('los_mpc', '0')] > 0.1
    assert steady[('ilos_mpc', '0')] < 0.01
    # the second leg (20 m, 100 s) is no transect: it ends inside the turn's transient, and
    # the verdict is the first leg's
    assert {r['transect'] for r in rows if r['leg'] == '1'} == {'False'}
    (verdict,) = doc['verdicts']
    assert verdict['current_m_s'] == 0.05
    assert verdict['ilos_below'] and not verdict['los_below']
    assert verdict['los_mpc_worst_steady_m'] == pytest.approx(steady[('los_mpc', '0')])
    text = (study / 'summary.md').read_text()
    assert '## Verdict' in text and '| 0.05 |' in text
    for name in ('steady_y.png', 'tracks.png', 'cross_track.png'):
        assert (study / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n', name


def test_a_cluster_gives_the_same_rows(tmp_path: Path) -> None:
    """The same (tiny) study on a one-worker LocalCluster and in this process."""
    route = _route(tmp_path, '0.0, 0.0, 10.0, 0.0, 10.0, 10.0')
    args = ['--route', str(route), '--currents', '0', '0.1', '--methods', 'constant_3.2',
            '--duration', '40', '--quiet']
    assert route_study.main(['--out', str(tmp_path / 'here'), '--workers', '0', *args]) == 0
    assert route_study.main(['--out', str(tmp_path / 'dask'), '--workers', '1', *args]) == 0
    here = (tmp_path / 'here' / 'legs.csv').read_text()
    assert here == (tmp_path / 'dask' / 'legs.csv').read_text()
    assert len(here.splitlines()) == 1 + 2 * 2


@pytest.mark.parametrize('args, message', [
    (['--methods', 'pid'], "--methods: unknown ['pid']"),
    (['--currents', 'nan'], '--currents: nan must be a finite speed'),
    (['--currents', '-0.1'], '--currents: -0.1 must be'),
    (['--duration', '0'], '--duration: 0.0 must be a positive'),
    (['--workers', '-1'], '--workers = -1 must be >= 0'),
    (['--currents', '0.25'], '--currents: 0.25 m/s leaves leg 0 no headway at u_d = 0.2'),
])
def test_bad_arguments_are_named(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                 args: list[str], message: str) -> None:
    assert route_study.main(['--out', str(tmp_path / 'x'), *args]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / 'x').exists()


def test_an_existing_output_folder_is_refused(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    assert route_study.main(['--out', str(tmp_path), '--quiet']) == 2
    assert 'exists' in capsys.readouterr().err


def test_the_default_duration_is_the_route_in_the_strongest_current() -> None:
    """|v d - c| = u_d on each leg: across a leg the ground speed is sqrt(u_d^2 - c^2), along
    it u_d + c, against it u_d - c; the default run length covers the whole route in the
    strongest current of the study (at 0.1 m/s across the survey's transects the old default,
    the length at u_d, ended before the route's end)."""
    east = Route.from_enu_points([(0.0, 0.0), (30.0, 0.0), (30.0, 10.0), (30.0, 0.0)], 'odom')
    north = math.pi / 2  # the current flows north (ENU, from east)
    t = route_study.route_time(east, 0.1, north, 0.2)
    assert t == pytest.approx(30.0 / math.sqrt(0.2**2 - 0.1**2) + 10.0 / 0.3 + 10.0 / 0.1)
    assert route_study.route_time(east, 0.0, north, 0.2) == pytest.approx(50.0 / 0.2)
    survey = load_route(REPO / 'config' / 'routes' / 'survey.yaml')
    runs = route_study.plan(survey, [0.0, 0.02, 0.1], 90.0, ['los_mpc'], None)
    expect = round(route_study.route_time(survey, 0.1, north, 0.2) + 120.0)
    assert {r.duration for r in runs} == {expect} and expect > sum(survey.lengths) / 0.2 + 120
    still = route_study.plan(survey, [0.0], 90.0, ['los_mpc'], None)
    assert still[0].duration == round(sum(survey.lengths) / 0.2 + 120.0) == 2200
