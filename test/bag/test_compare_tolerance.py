"""``los_mpc_bag compare --tolerance``: the golden-run gate a user's CI can call (exit 5 and the
first divergence when a run leaves the golden run's band)."""

from __future__ import annotations

from pathlib import Path

import pytest

from los_mpc_guidance.tools.bag_cli import EXIT_DIVERGES, EXIT_OK, EXIT_USAGE, main

REPO = Path(__file__).resolve().parents[2]
GOLDEN = REPO / 'test' / 'data' / 'golden_bag'
RUN = REPO / 'examples' / 'lmg_monitor' / 'test' / 'data' / 'golden_run'


def test_a_run_inside_its_own_band_passes(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                          ) -> None:
    assert main(['compare', str(RUN), str(RUN), '--out', str(tmp_path), '--names', 'golden',
                 'new', '--tolerance', 'cross_track=1e-9']) == EXIT_OK
    assert 'new: inside the band of golden golden' in capsys.readouterr().out


def test_a_run_outside_the_band_exits_5_naming_where(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    code = main(['compare', str(RUN), str(GOLDEN), '--out', str(tmp_path), '--names', 'golden',
                 'synthetic', '--tolerance', 'cross_track=0.01'])
    out = capsys.readouterr().out
    assert code == EXIT_DIVERGES, out
    assert 'synthetic: OUTSIDE the band of golden golden: guidance/' in out and 'diverges at t =' in out


def test_a_bad_tolerance_is_a_usage_error(tmp_path: Path) -> None:
    assert main(['compare', str(RUN), str(RUN), '--out', str(tmp_path),
                 '--tolerance', 'speed=1']) == EXIT_USAGE
