"""The guidance core imports no rclpy and no message package (conventions of the anchors)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

CORE = Path(__file__).resolve().parents[2] / 'los_mpc_guidance' / 'core'
FORBIDDEN = ('rclpy', 'std_msgs', 'nav_msgs', 'geometry_msgs', 'diagnostic_msgs',
             'rosgraph_msgs', 'builtin_interfaces', 'rosidl_runtime_py')


def test_no_core_module_imports_ros() -> None:
    files = sorted(CORE.glob('*.py'))
    assert len(files) >= 8
    for path in files:
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            for name in names:
                assert name.split('.')[0] not in FORBIDDEN, f'{path.name} imports {name}'


def test_importing_the_core_loads_no_ros_module() -> None:
    modules = ', '.join(f'los_mpc_guidance.core.{p.stem}' for p in sorted(CORE.glob('*.py'))
                        if p.stem != '__init__')
    code = (f'import sys, importlib\n'
            f'for m in "{modules}".split(", "): importlib.import_module(m)\n'
            f'bad = [m for m in sys.modules if m.split(".")[0] in {FORBIDDEN!r}]\n'
            f'print(bad); sys.exit(1 if bad else 0)\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         cwd=CORE.parents[1], timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr
