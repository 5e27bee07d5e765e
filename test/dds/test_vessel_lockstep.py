"""The Otter through the whole stack over DDS, in lockstep with noisy odometry:
``scripts/run_stack.sh --vessel otter --noise 0.5 1 7`` runs every node on the Otter's file, the
plant's odometry carries the seeded noise, and the run equals its headless twin to the bit
(which draws the same numbers at the same stamps). Also run_stack.sh's refusals of a bad
``--noise`` or a ``--vessel`` that breaks Theorem 1 (exit 2, naming the rule, nothing started).

Lockstep: the comparison is on values, not on wall time (a loaded machine only makes it slower);
the subprocess timeouts are only a bound on a hung run, far above what a run needs."""

from __future__ import annotations

import dataclasses
import subprocess
from pathlib import Path

import pytest
import yaml

from los_mpc_guidance.bag.reader import open_bag
from los_mpc_guidance.core.noise import NoiseParams
from los_mpc_guidance.core.simulation import simulate
from los_mpc_guidance.core.vessels import load_vessel
from los_mpc_guidance.tools.stack_bench import default_config
from los_mpc_guidance.tools.twin import twin_config
from los_mpc_guidance.tools.twin_check import compare

# dds_half: balances the halves (scripts/test.sh; the dds half mostly waits)
pytestmark = [pytest.mark.dds, pytest.mark.lockstep, pytest.mark.dds_half]

REPO = Path(__file__).resolve().parents[2]
SIM_S = 10.0  # s: 501 odometry messages, 10 planner ticks; the Otter settles in about 12 s


def _run_stack(env: dict[str, str], *args: str, timeout: float = 900.0
               ) -> subprocess.CompletedProcess[str]:
    env = dict(env)
    env.pop('ROS_LOG_DIR', None)
    env['LMG_DOMAIN_CHECK_WAIT'] = '0.5'
    return subprocess.run([str(REPO / 'scripts' / 'run_stack.sh'), *args], env=env,
                          capture_output=True, text=True, timeout=timeout,
                          start_new_session=True)


@pytest.mark.timeout(900)  # one 10-s lockstep run with the recorder: 100 s on a loaded 2-core
# machine, over 180 s beside other work (a bound on a hung run, not on its pace)
def test_the_otter_with_noisy_odometry_equals_its_twin_in_lockstep(
        ros_env: dict[str, str], tmp_path: Path) -> None:
    out = tmp_path / 'run'
    p = _run_stack(ros_env, '--vessel', 'otter', '--noise', '0.5', '1', '7',
                   '--duration', f'{SIM_S:g}', '--out', str(out))
    text = p.stdout + p.stderr
    assert p.returncode == 0, text
    assert 'twin: equal to its headless twin (bit-identical): 501 odometry' in text, text
    otter = load_vessel('otter')
    for node in ('vessel_plant', 'autopilot', 'mpc_planner'):
        assert f'vessel.file = {otter.path.resolve()}' in \
            (out / 'logs' / f'{node}.log').read_text(), node
    cfg = twin_config([default_config(), out / 'run_params.yaml'], SIM_S)
    assert cfg.vessel == otter.params and cfg.noise == NoiseParams.degrees(0.5, 1.0, 7)
    bag = open_bag(out / 'bag')
    same = compare(bag, simulate(cfg))
    assert same.identical and same.odometry == 501 and same.ticks == 10, same.line()
    # the odometry in the bag is noisy: without the noise the twin is decimetres off
    clean = compare(bag, simulate(dataclasses.replace(cfg, noise=NoiseParams())))
    assert not clean.equal and clean.max_dy > 0.3, clean.line()
    overlay = yaml.safe_load((out / 'run_params.yaml').read_text())
    assert overlay['/**']['ros__parameters']['plausibility']['jump_tolerance'] == 4.0


@pytest.mark.parametrize('args, match', [
    (['--noise', '0.5', '1'], '--noise needs three numbers'),
    (['--noise', '0.5', '-1', '3'], '--noise needs three numbers'),
])
def test_run_stack_refuses_a_bad_vessel_or_noise(ros_env: dict[str, str], tmp_path: Path,
                                                 args: list[str], match: str) -> None:
    out = tmp_path / 'run'
    # (the bad option last: --noise takes the next three words)
    p = _run_stack(ros_env, '--duration', '2', '--no-record', '--out', str(out), *args,
                   timeout=300.0)
    assert p.returncode == 2, p.stdout + p.stderr
    assert match in p.stderr and 'started' not in p.stdout
    assert not out.exists()


def test_run_stack_refuses_a_vessel_breaking_theorem_1(ros_env: dict[str, str],
                                                       tmp_path: Path) -> None:
    doc = yaml.safe_load(load_vessel('otter').path.read_text())
    doc['stability']['delta1']['value'] = 1.4
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump(doc))
    p = _run_stack(ros_env, '--vessel', str(bad), '--duration', '2', '--no-record',
                   '--out', str(tmp_path / 'run'), timeout=300.0)
    assert p.returncode == 2, p.stdout + p.stderr
    assert 'breaks Theorem 1: Delta1 must exceed 2 X_d / Y_d = 1.4277 m' in p.stderr
