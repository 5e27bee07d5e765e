"""The colcon install has the real ROS 2 layout that `ros2 run los_mpc_guidance <exe>` uses."""

from __future__ import annotations

import ast
import os
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from lmg_install import PREFIX

REPO = Path(__file__).resolve().parents[2]


def _console_scripts() -> tuple[str, ...]:
    """The executables setup.py declares (``entry_points['console_scripts']``), read from its
    source without running it."""
    tree = ast.parse((REPO / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == 'entry_points':
            entry_points = ast.literal_eval(node.value)
            return tuple(e.split('=', 1)[0].strip() for e in entry_points['console_scripts'])
    raise AssertionError('setup.py has no entry_points keyword')


EXECUTABLES = _console_scripts()


def test_package_xml_is_format_3_ament_python() -> None:
    root = ET.parse(REPO / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == 'los_mpc_guidance'
    assert root.find('export/build_type').text == 'ament_python'  # type: ignore[union-attr]
    deps = {e.text for e in root.iter('exec_depend')}
    assert {'rclpy', 'std_msgs', 'nav_msgs', 'diagnostic_msgs', 'rosgraph_msgs'} <= deps


def test_install_has_the_ament_marker_package_xml_config_and_executables() -> None:
    if not PREFIX.is_dir():
        pytest.fail('no colcon install: run scripts/setup.sh (scripts/test.sh does)')
    assert (PREFIX / 'share/ament_index/resource_index/packages/los_mpc_guidance').is_file()
    assert (PREFIX / 'share/los_mpc_guidance/package.xml').is_file()
    configs = sorted(p.name for p in (PREFIX / 'share/los_mpc_guidance/config').glob('*.yaml'))
    assert configs == sorted(p.name for p in (REPO / 'config').glob('*.yaml'))
    # the nodes and the tools the README names, at least (so a parse that found nothing fails)
    assert {'vessel_plant', 'autopilot', 'mpc_planner', 'mcap_recorder', 'los_mpc_fuzz',
            'los_mpc_stack_bench'} <= set(EXECUTABLES), EXECUTABLES
    for exe in EXECUTABLES:
        path = PREFIX / 'lib' / 'los_mpc_guidance' / exe
        assert path.is_file() and os.access(path, os.X_OK), exe


def test_an_installed_executable_runs_like_ros2_run(tmp_path: Path) -> None:
    """What `ros2 run los_mpc_guidance los_mpc_paper` does: find the prefix through the ament
    index on AMENT_PREFIX_PATH, run <prefix>/lib/<pkg>/<exe>."""
    env = dict(os.environ)
    prefixes = [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    found = [Path(p) for p in prefixes
             if (Path(p) / 'share/ament_index/resource_index/packages/los_mpc_guidance').is_file()]
    assert found, 'los_mpc_guidance is not on AMENT_PREFIX_PATH (source scripts/env.sh)'
    exe = found[0] / 'lib' / 'los_mpc_guidance' / 'los_mpc_paper'
    out = subprocess.run([str(exe), '--help'], capture_output=True, text=True, env=env,
                         cwd=tmp_path, timeout=120)
    assert out.returncode == 0, out.stderr
    assert '--out' in out.stdout


def test_setup_does_not_rebuild_when_nothing_changed() -> None:
    """scripts/setup.sh (every start of run_stack.sh and test.sh) runs colcon only when a source
    changed: run twice, the second does nothing (the first may build, if this tree changed)."""
    repo = Path(__file__).resolve().parents[2]
    for _ in range(2):
        out = subprocess.run([str(repo / 'scripts' / 'setup.sh')], capture_output=True, text=True,
                             timeout=300, cwd=repo)
        assert out.returncode == 0, out.stdout + out.stderr
    assert '[setup]' not in out.stdout, out.stdout


def test_test_modules_have_unique_names() -> None:
    """pytest imports test modules by basename (rootdir mode, no __init__.py): two folders with
    a test_spec.py made the whole collection error out."""
    import collections
    root = Path(__file__).resolve().parents[2]
    names = collections.Counter(p.name for d in ('test', 'examples')
                                for p in (root / d).rglob('test_*.py'))
    assert [n for n, k in names.items() if k > 1] == []


def test_run_stack_has_no_command_substitution_while_its_signal_trap_can_fire() -> None:
    """bash 5.2 runs a trap that lands while it parses a `$(...)` with the parser's state: the
    trap then fails ("interrupt trap: line 2: unexpected EOF while looking for matching `)'")
    and run_stack.sh exited 2 instead of 130, or the `$(...)` expanded to nothing (a loaded run
    of test_run_stack_signals.py found it; a 60-signal loop over `[ "$(date +%s)" -lt .. ]`
    ended the loop twice). From the first node's start to the end of the wait loop, and in
    stop_pid, the script uses no command substitution."""
    text = (REPO / 'scripts' / 'run_stack.sh').read_text()
    code = '\n'.join(line.split(' #')[0] for line in text.splitlines()
                     if not line.lstrip().startswith('#'))
    start = code.index('start() {')
    loop_end = code.index('\nstop_all\n', start)
    stop_pid = code[code.index('stop_pid() {'):code.index('\n}\n', code.index('stop_pid() {'))]
    for name, region in (('start to the end of the wait loop', code[start:loop_end]),
                         ('stop_pid', stop_pid)):
        found = [ln for ln in region.splitlines()
                 if '`' in ln or '$(' in ln.replace('$((', '')]
        assert not found, (name, found)
