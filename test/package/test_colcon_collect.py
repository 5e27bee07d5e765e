"""``colcon test`` collects the suite that ``pytest`` collects in the repository: the same test
ids (``test/`` and ``examples/lmg_monitor/test``), so that its "N passed" is the suite's count.

Both are collected (``--collect-only``, nothing runs) in child processes at once; colcon writes
its results into a build folder of this test's own, not into the repository's ``build/``."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
#: a test id as ``pytest --collect-only -q`` prints it
_ID = re.compile(r'^((?:test|examples)/[^\s:]+\.py::.+?)\s*$', re.MULTILINE)
_COUNT = re.compile(r'^(\d+) tests? collected', re.MULTILINE)


def _ids(out: str) -> tuple[list[str], list[int]]:
    return _ID.findall(out), [int(n) for n in _COUNT.findall(out)]


# two collections of the whole suite on a loaded 2-core machine took 50 s and 40 s here: the
# bound is the collections' timeout, wide on purpose (a busy CI machine)
@pytest.mark.timeout(900)
def test_colcon_test_collects_the_same_tests_as_pytest(tmp_path: Path) -> None:
    colcon = shutil.which('colcon')
    if colcon is None:
        pytest.fail('colcon is not on PATH: run scripts/setup.sh and source scripts/env.sh')
    install = REPO / 'install'
    if not (install / 'los_mpc_guidance').is_dir():
        pytest.fail('no colcon install: run scripts/setup.sh (scripts/test.sh does)')
    plain = subprocess.Popen([sys.executable, '-m', 'pytest', '--collect-only', '-q'],
                             cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             text=True)
    under = subprocess.Popen(
        [colcon, '--log-base', str(tmp_path / 'log'), 'test', '--base-paths', str(REPO),
         '--packages-select', 'los_mpc_guidance', '--build-base', str(tmp_path / 'build'),
         '--install-base', str(install), '--event-handlers', 'console_direct+',
         '--pytest-args', '--collect-only', '-q'],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        out_plain, _ = plain.communicate(timeout=800)
        out_colcon, _ = under.communicate(timeout=800)
    finally:
        for p in (plain, under):
            if p.poll() is None:
                p.kill()
                p.wait()
    ids_plain, n_plain = _ids(out_plain)
    ids_colcon, n_colcon = _ids(out_colcon)
    assert plain.returncode == 0 and len(n_plain) == 1, out_plain[-3000:]
    assert under.returncode == 0 and len(n_colcon) == 1, out_colcon[-3000:]
    assert n_plain[0] == len(ids_plain) and n_colcon[0] == len(ids_colcon)
    assert sorted(ids_colcon) == sorted(ids_plain), (
        f'colcon test collects {n_colcon[0]}, pytest {n_plain[0]}; only under colcon: '
        f'{sorted(set(ids_colcon) - set(ids_plain))[:10]}; only under pytest: '
        f'{sorted(set(ids_plain) - set(ids_colcon))[:10]}')
    # the example's tests are part of it, and so is this test
    assert any(i.startswith('examples/lmg_monitor/test/') for i in ids_colcon)
    assert any(i.startswith('test/package/test_colcon_collect.py::') for i in ids_colcon)
    assert len(ids_plain) > 400
