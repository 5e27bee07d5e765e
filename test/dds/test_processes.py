"""Node processes: a bad parameter (file or command line) makes the executable refuse to start
with one clear line naming the rule (exit code 2, no traceback); SIGINT and SIGTERM stop a
node cleanly (exit 0); the autopilot falls back to mu = 0 when mu stops; run_stack.sh runs the
whole stack from the config and says where its output went."""

from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

import pytest
from dds_helpers import (CONFIG, LIB, REPO, Observer, Processes, Spin, stack_argv, wait_for,
                         write_overlay)

pytestmark = pytest.mark.dds


@pytest.mark.parametrize('exe, params, match', [
    ('autopilot', {'stability': {'delta1': 3.0}},
     'stability.delta1 = 3.0 breaks Theorem 1: Delta1 must exceed 2 X_d / Y_d = 3.0968'),
    ('mpc_planner', {'stability': {'alpha': 1.0}}, 'stability.alpha = 1.0 breaks Theorem 1: '
                                                   'alpha must be in (0, 1)'),
    ('vessel_plant', {'odom_rate': -5.0}, 'odom_rate is outside its range'),
    # a string boolean over the config's true: rcl would keep the true without a word
    ('autopilot', {'clamp_per_step': 'false'},
     "clamp_per_step = 'false' in {overlay} must be a boolean, true or false"),
    ('mcap_recorder', {'all': 'false'}, "all = 'false' in {overlay} must be a boolean"),
    ('vessel_plant', {'initial': {'u': 1.0e200}},
     'initial.u, initial.v = (1e+200, 0.0) m/s: the speed sqrt(u^2 + v^2) = 1e+200 m/s must be '
     'at most plausibility.max_speed = 3 m/s'),
])
def test_bad_parameter_file_refuses_start_naming_the_rule(
        ros_env: dict[str, str], tmp_path: Path, exe: str, params: dict[str, object],
        match: str) -> None:
    overlay = write_overlay(tmp_path / 'bad.yaml', {exe: params})
    out = subprocess.run([str(LIB / exe), *stack_argv(overlay, sim_time=False)], env=ros_env,
                         capture_output=True, text=True, timeout=30)
    text = out.stdout + out.stderr
    assert out.returncode == 2, text
    assert match.format(overlay=overlay) in text and 'refusing to start' in text
    assert 'Traceback' not in text


def test_malformed_parameter_file_refuses_start(ros_env: dict[str, str], tmp_path: Path) -> None:
    bad = tmp_path / 'broken.yaml'
    bad.write_text('autopilot:\n  ros__parameters:\n    delta0: [6.0\n')
    out = subprocess.run([str(LIB / 'autopilot'), '--ros-args', '--params-file', str(bad)],
                         env=ros_env, capture_output=True, text=True, timeout=30)
    text = out.stdout + out.stderr
    assert out.returncode == 2, text
    assert 'Traceback' not in text and 'broken.yaml' in text


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_nodes_stop_cleanly_on_signals(procs: Processes, spin: Spin, sig: int) -> None:
    for name in ('vessel_plant', 'autopilot', 'mpc_planner'):
        procs.start(name, stack_argv(None, sim_time=False))
    obs = spin.add(Observer(spin.ctx, sim_time=False))
    wait_for(lambda: len(obs.rec.mu) >= 1 and len(obs.rec.odom) > 10, 30.0, 'the stack running')
    for name in ('mpc_planner', 'autopilot', 'vessel_plant'):
        assert procs.stop(name, sig, timeout=10.0) == 0, procs.log(name)
        assert 'Traceback' not in procs.log(name)


def test_autopilot_uses_mu_zero_when_mu_stops(procs: Processes, spin: Spin,
                                             tmp_path: Path) -> None:
    overlay = write_overlay(tmp_path / 'o.yaml', {'autopilot': {'mu_timeout': 0.5}})
    for name in ('vessel_plant', 'autopilot'):  # no planner: mu never arrives
        procs.start(name, stack_argv(overlay, sim_time=False))
    obs = spin.add(Observer(spin.ctx, sim_time=False))
    wait_for(lambda: any(d.get('mu_timeouts') == '1' for d in obs.diagnostics('/autopilot')),
             20.0, 'the autopilot to report the mu timeout')
    wait_for(lambda: len(obs.rec.delta) > 20, 10.0, 'Delta')
    assert {round(d, 12) for _, d in obs.rec.delta} == {6.0}  # Delta held (mu = 0)
    assert 'using mu = 0' in procs.log('autopilot')


def test_run_stack_script(ros_env: dict[str, str], tmp_path: Path) -> None:
    out_dir = tmp_path / 'run'
    env = dict(ros_env)
    env.pop('ROS_LOG_DIR', None)
    p = subprocess.run([str(REPO / 'scripts' / 'run_stack.sh'), '--duration', '20', '--rtf', '10',
                        '--no-record', '--out', str(out_dir)], env=env, capture_output=True,
                       text=True, timeout=120, start_new_session=True)
    assert p.returncode == 0, p.stdout + p.stderr
    assert f'output: {out_dir}' in p.stdout
    assert p.stdout.strip().splitlines()[-1] == '[run_stack] simulated 20.0 of 20.0 s'
    for name in ('vessel_plant', 'autopilot', 'mpc_planner'):
        log = (out_dir / 'logs' / f'{name}.log').read_text()
        assert 'Traceback' not in log and 'ERROR' not in log, log
    assert 'simulated 20.000 s' in (out_dir / 'logs' / 'vessel_plant.log').read_text()
    assert CONFIG.is_file() and os.access(REPO / 'scripts' / 'run_stack.sh', os.X_OK)


def test_run_stack_stops_its_children_on_sigint(ros_env: dict[str, str], tmp_path: Path) -> None:
    out_dir = tmp_path / 'run'
    env = dict(ros_env)
    env.pop('ROS_LOG_DIR', None)
    p = subprocess.Popen([str(REPO / 'scripts' / 'run_stack.sh'), '--duration', '1000', '--rtf',
                          '1', '--no-record', '--out', str(out_dir)], env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True)
    try:
        plant_log = out_dir / 'logs' / 'vessel_plant.log'
        wait_for(lambda: plant_log.is_file() and 'simulated time starts' in plant_log.read_text(),
                 60.0, 'the stack to start')
        os.kill(p.pid, signal.SIGINT)
        text, _ = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(5)
    assert p.returncode == 130, text
    assert 'interrupted' in text and f'output: {out_dir}' in text
    pids = [int(line.rsplit('pid ', 1)[1].rstrip(')')) for line in text.splitlines()
            if 'started' in line and '(pid ' in line]
    assert len(pids) == 3
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)


ROS2_STANDIN = """#!/usr/bin/env bash
# stand-in for ros2cli: `ros2 pkg prefix|executables` and `ros2 run` as ros2cli does them
prefix={prefix}
case "$1 $2" in
  "pkg prefix") echo "$prefix" ;;
  "pkg executables") for f in "$prefix"/lib/los_mpc_guidance/*; do
                       echo "los_mpc_guidance $(basename "$f")"; done ;;
  "run los_mpc_guidance") shift 2; exe=$1; shift; echo "$exe" >> {calls}
                          exec "$prefix/lib/los_mpc_guidance/$exe" "$@" ;;
  *) exit 1 ;;
esac
"""


def test_run_stack_uses_ros2_run_when_ros2_is_on_path(ros_env: dict[str, str],
                                                      tmp_path: Path) -> None:
    bin_dir, calls = tmp_path / 'bin', tmp_path / 'ros2_run_calls.txt'
    bin_dir.mkdir()
    shim = bin_dir / 'ros2'
    shim.write_text(ROS2_STANDIN.format(prefix=LIB.parents[1], calls=calls))
    shim.chmod(0o755)
    env = dict(ros_env)
    env.pop('ROS_LOG_DIR', None)
    env['PATH'] = f'{bin_dir}:{env["PATH"]}'
    out_dir = tmp_path / 'run'
    p = subprocess.run([str(REPO / 'scripts' / 'run_stack.sh'), '--duration', '10', '--rtf', '10',
                        '--no-record', '--out', str(out_dir)], env=env, capture_output=True,
                       text=True, timeout=120, start_new_session=True)
    assert p.returncode == 0, p.stdout + p.stderr
    assert sorted(calls.read_text().split()) == ['autopilot', 'mpc_planner', 'vessel_plant']
    assert 'simulated 10.000 s' in (out_dir / 'logs' / 'vessel_plant.log').read_text()


def _run_stack(env: dict[str, str], *args: str, timeout: float = 120.0
               ) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(REPO / 'scripts' / 'run_stack.sh'), *args], env=env,
                          capture_output=True, text=True, timeout=timeout,
                          start_new_session=True)


def test_run_stack_refuses_a_second_stack_on_its_domain(procs: Processes, ros_env: dict[str, str],
                                                        tmp_path: Path) -> None:
    """An autopilot already runs on this ROS_DOMAIN_ID: run_stack.sh refuses to start, naming
    the domain and the node, and creates no output folder."""
    procs.start('autopilot', ['--ros-args', '--params-file', str(CONFIG)])
    env = dict(ros_env)
    env.pop('ROS_LOG_DIR', None)
    check = [str(Path(os.environ.get('VIRTUAL_ENV', '')) / 'bin' / 'python')
             if os.environ.get('VIRTUAL_ENV') else 'python3',
             '-m', 'los_mpc_guidance.tools.domain_check', '--wait', '1.0', 'autopilot']
    wait_for(lambda: subprocess.run(check, env=env, capture_output=True, text=True,
                                    timeout=30).returncode == 1, 60.0,
             'the autopilot on the graph')
    out_dir = tmp_path / 'run'
    # run_stack.sh watches the graph for 2 s by default; a starved autopilot (two busy loops
    # beside the suite) once answered discovery later than that, so the refusal is tested with a
    # wider window (the check returns as soon as it sees the node)
    env['LMG_DOMAIN_CHECK_WAIT'] = '15.0'
    p = _run_stack(env, '--duration', '5', '--rtf', '10', '--no-record', '--out', str(out_dir))
    assert p.returncode == 2, p.stdout + p.stderr
    assert f'ROS_DOMAIN_ID={ros_env["ROS_DOMAIN_ID"]} already has nodes of a stack: /autopilot' \
        in p.stderr
    assert not out_dir.exists() and 'started' not in p.stdout
    assert procs.procs['autopilot'].poll() is None  # the running stack is left alone


def test_every_run_gets_its_own_output_folder(ros_env: dict[str, str], tmp_path: Path) -> None:
    """--out naming an existing folder is refused; the default runs/<UTC time> gets a suffix
    when that folder exists (here: every second of the next minutes is taken)."""
    import datetime as dt
    env = dict(ros_env)
    env.pop('ROS_LOG_DIR', None)
    taken = tmp_path / 'taken'
    taken.mkdir()
    p = _run_stack(env, '--duration', '2', '--rtf', '10', '--no-record', '--out', str(taken))
    assert p.returncode == 2 and 'exists' in p.stderr and 'every run gets its own' in p.stderr
    assert list(taken.iterdir()) == []  # nothing written into it
    runs = tmp_path / 'runs'
    now = dt.datetime.now(dt.timezone.utc)
    stamps = {(now + dt.timedelta(seconds=s)).strftime('%Y%m%dT%H%M%SZ')
              for s in range(-5, 180)}
    for s in stamps:
        (runs / s).mkdir(parents=True)
    env['LMG_RUNS_DIR'] = str(runs)
    p = _run_stack(env, '--duration', '2', '--rtf', '10', '--no-record')
    assert p.returncode == 0, p.stdout + p.stderr
    out = Path(p.stdout.rsplit('output: ', 1)[1].splitlines()[0].strip())
    assert out.parent == runs and out.name.endswith('-2') and out.name[:-2] in stamps
    assert (out / 'logs' / 'vessel_plant.log').is_file()
    assert all(list((runs / s).iterdir()) == [] for s in stamps)  # none written into
