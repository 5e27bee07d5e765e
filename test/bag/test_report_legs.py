"""``los_mpc_bag report`` on a route run: the per-leg block of the summary and ``legs`` in
metrics.json come from the bag's stamped ``guidance/state`` (its 5th element, the active leg);
a one-leg run has neither, so the single-line reports stay as they were."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from los_mpc_guidance.tools.bag_report import Run, summary_text, write_metrics


def _route_run() -> Run:
    # leg 0 for 100 s (y decays from 4 m), leg 1 from t = 100 s (y jumps to 3 m, decays)
    t = np.arange(0.0, 200.0, 0.5)
    leg = (t >= 100.0).astype(float)
    y = np.where(leg == 0, 4.0 * np.exp(-t / 10.0), 3.0 * np.exp(-(t - 100.0) / 10.0))
    run = Run('r', Path('r'), 200.0, t.size)
    run.y, run.leg, run.delta = (t, y), (t, leg), (t, np.full(t.size, 5.0))
    return run


def test_a_route_run_is_reported_per_leg(tmp_path: Path) -> None:
    run = _route_run()
    legs = run.leg_metrics()
    assert [g['leg'] for g in legs] == [0, 1]
    assert legs[1]['t_start_s'] == 100.0 and legs[0]['t_end_s'] == 99.5
    # settled into 0.05 m: 4 e^(-t/10) < 0.05 from t = 43.8 s; 3 e^(-t/10) from 40.9 s after
    # the switch (on the 0.5-s grid: 44.0 and 41.0)
    assert legs[0]['settle_s'] == 44.0 and legs[1]['settle_s'] == 41.0
    text = summary_text(run, [], None)
    assert 'route: 2 legs, 1 switch (at 100.0 s)' in text, text
    assert re.search(r'^    leg 1: 100\.0-199\.5 s, settled into 0\.05 m after 41\.0 s, ', text,
                     re.M), text
    doc = json.loads(write_metrics([run], tmp_path / 'm.json').read_text())
    assert [g['leg'] for g in doc['runs']['r']['legs']] == [0, 1]


def test_a_one_leg_run_has_no_leg_block(tmp_path: Path) -> None:
    run = _route_run()
    run.leg = (run.leg[0], np.zeros(run.leg[0].size))
    assert run.leg_metrics() == []
    assert 'route:' not in summary_text(run, [], None)
    doc = json.loads(write_metrics([run], tmp_path / 'm.json').read_text())
    assert 'legs' not in doc['runs']['r']
    run.leg = (np.zeros(0), np.zeros(0))  # a bag from before routes: no leg element
    assert run.leg_metrics() == []
