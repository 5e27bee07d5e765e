"""``los_mpc_recorder_bench`` in a few seconds: every step records what it published, and the
figures are written as JSON (the installed console script, over loopback DDS)."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
from conftest import LIB

# a benchmark's run (scripts/test.sh --benchmarks), not part of the CI suite
pytestmark = [pytest.mark.dds, pytest.mark.benchmark]


def test_recorder_bench_smoke(ros_env: dict[str, str], tmp_path: Path) -> None:
    env = dict(ros_env)
    env['LMG_BENCH_DOMAIN'] = env['ROS_DOMAIN_ID']
    out = tmp_path / 'bench.json'
    r = subprocess.run([str(LIB / 'los_mpc_recorder_bench'), '--seconds', '1',
                        '--odom-rates', '100', '--float-rates', '200', '--rtf', '1',
                        '--json', str(out)], env=env, capture_output=True, text=True,
                       timeout=180)
    assert r.returncode == 0, r.stdout + r.stderr
    doc = json.loads(out.read_text())
    kinds = [s['kind'] for s in doc['steps']]
    assert kinds == ['odom', 'float64', 'stack']
    for s in doc['steps']:
        assert s['published'] > 0 and s['recorded'] == s['published'] and s['loss'] == 0, s
        assert s['cpu_percent'] > 0
    assert 'stack profile x1' in r.stdout and 'recorder CPU' in r.stdout
