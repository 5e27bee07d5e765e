"""The launch file's ``vessel`` argument, read from its own source (no launch install needed):
the vessel file's path and u_d, a bad vessel refused naming the argument and the rule, and a
route's default duration at the vessel's u_d."""

from __future__ import annotations

import ast
import os
from pathlib import Path
from typing import Any

import pytest
import yaml

from los_mpc_guidance.core.route import load_route
from los_mpc_guidance.core.vessels import load_vessel

REPO = Path(__file__).resolve().parents[2]
LAUNCH_FILE = REPO / 'launch' / 'los_mpc_guidance.launch.py'


def _launch_function(name: str) -> Any:
    tree = ast.parse(LAUNCH_FILE.read_text(), filename=str(LAUNCH_FILE))
    fn = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == name)
    ns: dict[str, Any] = {'os': os}
    exec(compile(ast.Module(body=[fn], type_ignores=[]), str(LAUNCH_FILE), 'exec'), ns)
    return ns[name]


def test_the_vessel_argument(tmp_path: Path) -> None:
    vessel = _launch_function('_vessel')
    assert vessel('') == ('', None)
    otter = load_vessel('otter')
    assert vessel('otter') == (str(otter.path.resolve()), 1.5)
    with pytest.raises(ValueError, match=r"vessel:='nosuch': unknown vessel 'nosuch'"):
        vessel('nosuch')
    doc = yaml.safe_load(otter.path.read_text())
    doc['stability']['delta1']['value'] = 1.4
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump(doc))
    with pytest.raises(ValueError, match=r'vessel:=.*breaks Theorem 1'):
        vessel(str(bad))
    duration = _launch_function('_duration')
    zigzag = str(REPO / 'config/routes/zigzag.yaml')
    length = sum(load_route(zigzag).lengths)
    assert duration('', zigzag, 1.5) == round(length / 1.5 + 60.0)
    assert duration('', zigzag) == round(length / 0.2 + 60.0)
