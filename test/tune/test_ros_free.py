"""The tuning package, like the core, loads no ROS module (it runs on dask workers)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
FORBIDDEN = ('rclpy', 'std_msgs', 'nav_msgs', 'geometry_msgs', 'diagnostic_msgs',
             'rosgraph_msgs', 'builtin_interfaces', 'rosidl_runtime_py')


def test_importing_the_tuning_package_loads_no_ros_module() -> None:
    modules = [f'los_mpc_guidance.tuning.{p.stem}'
               for p in sorted((REPO / 'los_mpc_guidance' / 'tuning').glob('*.py'))]
    code = (f'import sys, importlib\n'
            f'for m in {modules!r}: importlib.import_module(m)\n'
            f'bad = [m for m in sys.modules if m.split(".")[0] in {FORBIDDEN!r}]\n'
            f'print(bad); sys.exit(1 if bad else 0)\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         cwd=REPO, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
