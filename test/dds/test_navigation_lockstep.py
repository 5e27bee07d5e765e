"""10-Hz noisy odometry over DDS in lockstep, bit-identical to its headless twin:
``scripts/run_stack.sh --vessel otter --noise 0.5 1 7 --params nav.yaml`` with the plant's step
and the autopilot's rate at 10 Hz (lockstep serves one fix per step: core/navigation.py) and
noise on the velocities too. The twin (tools/twin.py) carries ``odom_rate``, ``control_rate``
and every ``noise.*`` from the same files.

Lockstep: the comparison is on values, not on wall time; the subprocess timeout is only a bound
on a hung run, far above what a run needs."""

from __future__ import annotations

import dataclasses
import math
import subprocess
from pathlib import Path

import pytest
import yaml

from los_mpc_guidance.bag.reader import open_bag
from los_mpc_guidance.core.noise import NoiseParams
from los_mpc_guidance.core.simulation import simulate
from los_mpc_guidance.tools.stack_bench import default_config
from los_mpc_guidance.tools.twin import twin_config
from los_mpc_guidance.tools.twin_check import compare

# dds_half: balances the halves (scripts/test.sh; the dds half mostly waits)
pytestmark = [pytest.mark.dds, pytest.mark.lockstep, pytest.mark.dds_half]

REPO = Path(__file__).resolve().parents[2]
SIM_S = 10.0  # s: 101 odometry messages at 10 Hz, 10 planner ticks
NAV = {'vessel_plant': {'ros__parameters': {
    'odom_rate': 10.0,
    'noise': {'u_std': 0.05, 'v_std': 0.05, 'r_std': math.radians(0.5), 'rate': 10.0}}},
    'autopilot': {'ros__parameters': {'control_rate': 10.0}}}


@pytest.mark.timeout(900)  # one 10-s lockstep run with the recorder at 10 Hz: well under the
# 50-Hz run's 100 s on a loaded 2-core machine (a bound on a hung run, not on its pace)
def test_10_hz_noisy_odometry_equals_its_twin_in_lockstep(ros_env: dict[str, str],
                                                          tmp_path: Path) -> None:
    nav = tmp_path / 'nav.yaml'
    nav.write_text(yaml.safe_dump(NAV))
    out = tmp_path / 'run'
    env = dict(ros_env)
    env.pop('ROS_LOG_DIR', None)
    env['LMG_DOMAIN_CHECK_WAIT'] = '0.5'
    p = subprocess.run([str(REPO / 'scripts' / 'run_stack.sh'), '--vessel', 'otter',
                        '--noise', '0.5', '1', '7', '--params', str(nav),
                        '--duration', f'{SIM_S:g}', '--out', str(out)],
                       env=env, capture_output=True, text=True, timeout=900.0,
                       start_new_session=True)
    text = p.stdout + p.stderr
    assert p.returncode == 0, text
    assert 'twin: equal to its headless twin (bit-identical): 101 odometry' in text, text
    cfg = twin_config([default_config(), out / 'run_params.yaml', nav], SIM_S)
    assert cfg.control_rate == 10.0 and cfg.noise == dataclasses.replace(
        NoiseParams.degrees(0.5, 1.0, 7), u_std=0.05, v_std=0.05, r_std=math.radians(0.5),
        rate=10.0)
    bag = open_bag(out / 'bag')
    same = compare(bag, simulate(cfg))
    assert same.identical and same.odometry == 101 and same.ticks == 10, same.line()
    # the velocities on the wire are noisy: without their noise the twin is off
    slow = compare(bag, simulate(dataclasses.replace(
        cfg, noise=dataclasses.replace(cfg.noise, u_std=0.0, v_std=0.0, r_std=0.0))))
    assert not slow.equal, slow.line()


def test_run_stack_refuses_a_missing_params_file(ros_env: dict[str, str],
                                                 tmp_path: Path) -> None:
    env = dict(ros_env)
    env.pop('ROS_LOG_DIR', None)
    p = subprocess.run([str(REPO / 'scripts' / 'run_stack.sh'), '--duration', '2',
                        '--no-record', '--out', str(tmp_path / 'run'),
                        '--params', str(tmp_path / 'nosuch.yaml')],
                       env=env, capture_output=True, text=True, timeout=300.0,
                       start_new_session=True)
    assert p.returncode == 2, p.stdout + p.stderr
    assert '--params' in p.stderr and 'no such (readable) file' in p.stderr
    assert not (tmp_path / 'run').exists()
