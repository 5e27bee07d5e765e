"""The shipped launch file and the files setup.py installs into share/los_mpc_guidance.

`launch` and `launch_ros` have no wheels on the registries CI installs from, so the launch file
is read here as source (its AST): the nodes it starts, its arguments and the parameter file it
gives them; its argument checks run from their own source. docs/install.md records the check
under the real `ros2 launch`.
"""

from __future__ import annotations

import ast
import os
import runpy
from pathlib import Path
from typing import Any

import pytest
import setuptools
from lmg_install import PREFIX

REPO = Path(__file__).resolve().parents[2]
LAUNCH_FILE = REPO / 'launch' / 'los_mpc_guidance.launch.py'
SHARE = 'share/los_mpc_guidance'
NODES = {'vessel_plant', 'autopilot', 'mpc_planner', 'mcap_recorder'}


def _setup_kwargs() -> dict[str, Any]:
    """The keyword arguments setup.py gives setuptools.setup (run in the repository)."""
    seen: dict[str, Any] = {}
    real = setuptools.setup
    cwd = os.getcwd()
    try:
        setuptools.setup = lambda **kw: seen.update(kw)  # type: ignore[assignment]
        os.chdir(REPO)
        runpy.run_path(str(REPO / 'setup.py'), run_name='__main__')
    finally:
        setuptools.setup = real  # type: ignore[assignment]
        os.chdir(cwd)
    return seen


def _installed_by_data_files() -> dict[str, str]:
    """Repository file (relative path) -> the share/ folder data_files installs it into."""
    out = {}
    for dest, files in _setup_kwargs()['data_files']:
        for f in files:
            out[f] = dest
    return out


def _shipped_files() -> list[str]:
    """Every file of config/ and launch/ in the repository (what a user of share/ needs)."""
    found = []
    for top in ('config', 'launch'):
        for p in sorted((REPO / top).rglob('*')):
            if p.is_file() and '__pycache__' not in p.parts:
                found.append(p.relative_to(REPO).as_posix())
    return found


def test_every_shipped_config_and_launch_file_is_in_data_files_at_its_own_path() -> None:
    installed = _installed_by_data_files()
    shipped = _shipped_files()
    assert 'config/routes/survey.yaml' in shipped and 'config/guidance.yaml' in shipped
    missing = [f for f in shipped if f not in installed]
    assert missing == [], f'not installed by setup.py data_files: {missing}'
    misplaced = {f: installed[f] for f in shipped
                 if installed[f] != f'{SHARE}/{os.path.dirname(f)}'}
    assert misplaced == {}, 'data_files must keep the folder under share/los_mpc_guidance'
    # and data_files names nothing that is not in the repository
    assert [f for f in installed if not (REPO / f).is_file()] == []


def test_the_colcon_install_has_every_shipped_file() -> None:
    if not PREFIX.is_dir():
        pytest.fail('no colcon install: run scripts/setup.sh (scripts/test.sh does)')
    share = PREFIX / SHARE
    absent = [f for f in _shipped_files() if not (share / f).is_file()]
    assert absent == [], f'not under {share} (scripts/setup.sh rebuilds): {absent}'


def test_colcon_sees_pytest_as_a_test_dependency() -> None:
    """colcon-core's pytest step runs only for a package with a `test` dependency on pytest;
    setuptools >= 72 drops `tests_require` (colcon then ran `setup.py test`: 0 tests, OK), so
    the dependency is the `test` extra, which colcon also reads."""
    for setup_py in (REPO, REPO / 'examples' / 'lmg_monitor'):
        text = (setup_py / 'setup.py').read_text()
        tree = ast.parse(text)
        kw = {k.arg: k.value for n in ast.walk(tree) if isinstance(n, ast.Call)
              and getattr(n.func, 'id', '') == 'setup' for k in n.keywords}
        extras = ast.literal_eval(kw['extras_require'])
        assert 'pytest' in extras['test'], setup_py


# ---- the launch file, read as source

def _launch_tree() -> ast.Module:
    return ast.parse(LAUNCH_FILE.read_text(), filename=str(LAUNCH_FILE))


def _node_calls(tree: ast.Module) -> list[dict[str, Any]]:
    """package (as written), executable and name (literals) of every ``Node(...)`` call."""
    calls = []
    for n in ast.walk(tree):
        if isinstance(n, ast.Call) and getattr(n.func, 'id', '') == 'Node':
            kw = {k.arg: k.value for k in n.keywords}
            calls.append({'package': ast.unparse(kw['package']),
                          'executable': ast.literal_eval(kw['executable']),
                          'name': ast.literal_eval(kw['name'])})
    return calls


def _launch_function(name: str) -> Any:
    """One top-level function of the launch file, compiled from its own source (module-level
    names it needs: ``os``)."""
    tree = _launch_tree()
    fn = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == name)
    ns: dict[str, Any] = {'os': os}
    exec(compile(ast.Module(body=[fn], type_ignores=[]), str(LAUNCH_FILE), 'exec'), ns)
    return ns[name]


def test_the_launch_file_starts_the_four_nodes_of_this_package_under_their_own_names() -> None:
    calls = _node_calls(_launch_tree())
    assert sorted(c['executable'] for c in calls) == sorted(NODES)
    for c in calls:
        assert c['name'] == c['executable']  # the names the nodes' trusted.* expect
        assert c['package'] == 'PACKAGE'
    package = next(ast.literal_eval(n.value) for n in _launch_tree().body
                   if isinstance(n, ast.Assign) and getattr(n.targets[0], 'id', '') == 'PACKAGE')
    assert package == 'los_mpc_guidance'
    scripts = {s.split('=')[0].strip() for s in _setup_kwargs()['entry_points']['console_scripts']}
    assert NODES <= scripts


def test_the_launch_file_declares_its_arguments_and_defaults_to_the_installed_guidance_yaml() -> None:
    tree = _launch_tree()
    args = next(n.value for n in tree.body
                if isinstance(n, ast.Assign) and getattr(n.targets[0], 'id', '') == 'ARGUMENTS')
    declared = {name: default for name, default, _ in ast.literal_eval(args)}
    assert declared == {'namespace': '', 'lockstep': 'true', 'record': 'true', 'route': '',
                        'output_dir': '', 'duration': '', 'params_file': '', 'vessel': ''}
    # the default parameter file: os.path.join(share, 'config', 'guidance.yaml')
    joins = [[ast.literal_eval(a) for a in n.args[1:]] for n in ast.walk(tree)
             if isinstance(n, ast.Call) and ast.unparse(n.func) == 'os.path.join'
             and n.args and ast.unparse(n.args[0]) == 'share'
             and all(isinstance(a, ast.Constant) for a in n.args[1:])]
    assert ['config', 'guidance.yaml'] in joins
    assert _installed_by_data_files()['config/guidance.yaml'] == f'{SHARE}/config'
    assert _installed_by_data_files()['launch/los_mpc_guidance.launch.py'] == f'{SHARE}/launch'


def test_the_launch_arguments_are_checked_with_a_message_naming_the_argument(
        tmp_path: Path) -> None:
    flag = _launch_function('_flag')
    assert flag('lockstep', 'true') is True and flag('record', 'False') is False
    with pytest.raises(ValueError, match=r"lockstep:='maybe': must be true or false"):
        flag('lockstep', 'maybe')

    route_file = _launch_function('_route_file')
    share = REPO  # the repository has the share/ layout of config/
    assert route_file(str(share), '') == ''
    assert route_file(str(share), 'zigzag') == str(REPO / 'config/routes/zigzag.yaml')
    own = tmp_path / 'r.yaml'
    own.write_text('route: {}\n')
    assert route_file(str(share), str(own)) == str(own)
    with pytest.raises(ValueError, match=r"route:='nosuch'.*shipped: survey, zigzag"):
        route_file(str(share), 'nosuch')

    duration = _launch_function('_duration')
    assert duration('', '') == 100.0  # the paper's experiment
    assert duration('42.5', '') == 42.5
    # with a route: its length at u_d (0.2 m/s) + 60 s, the rule of run_stack.sh --route
    from los_mpc_guidance.core.route import load_route
    length = sum(load_route(REPO / 'config/routes/zigzag.yaml').lengths)
    assert duration('', str(REPO / 'config/routes/zigzag.yaml')) == round(length / 0.2 + 60.0)
    for bad in ('-1', 'nan', 'inf', 'ten'):
        with pytest.raises(ValueError, match=rf"duration:='{bad}'"):
            duration(bad, '')
