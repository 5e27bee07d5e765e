"""Smoke test of the ``los_mpc_stack_bench`` benchmark: a few seconds at 50 Hz print figures.

The benchmark asserts nothing about speed; this checks that it runs the stack and prints every
figure it promises (finite numbers), nothing more.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from los_mpc_guidance.tools.stack_bench import node_command

# a benchmark's run (scripts/test.sh --benchmarks), not part of the CI suite
pytestmark = [pytest.mark.dds, pytest.mark.benchmark]


def test_stack_bench_prints_figures(ros_env: dict[str, str], ros_domain_id: int,
                                    tmp_path: Path) -> None:
    cmd = node_command('los_mpc_stack_bench') + [
        '--rate', '50', '--seconds', '3', '--warmup', '1', '--domain-id', str(ros_domain_id),
        '--workdir', str(tmp_path / 'bench')]
    run = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=120)
    out = run.stdout
    assert run.returncode == 0, out + run.stderr
    for figure in (r'autopilot period jitter .*p50 [\d.]+ ms, p99 [\d.]+ ms',
                   r'all commands +: n=\d+ min [\d.]+ p50 [\d.]+ .* p99 [\d.]+',
                   r'MPC: \d+ ticks, deadline misses \d+',
                   r'solve time +: n=\d+ .*p99 [\d.]+',
                   r'CPU \(% of one core\) / RSS MB: vessel_plant [\d.]+% / \d+ MB, autopilot '
                   r'[\d.]+% / \d+ MB, mpc_planner [\d.]+% / \d+ MB',
                   r'goals: '):
        assert re.search(figure, out), f'{figure!r} not in:\n{out}'
