"""pytest set-up of the repository's suite (test/ and examples/lmg_monitor/test).

The example package's tests import ``lmg_monitor``. Here ``scripts/setup.sh`` builds it; in a
ROS 2 workspace that built only los_mpc_guidance (``colcon build`` does not look inside a
package for another) it is not installed, so its source folder is put on ``sys.path``: it is
pure Python and its tests need nothing else of its install. When the example is tested as its
own package (``colcon test`` in its folder) this file is not read.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

if importlib.util.find_spec('lmg_monitor') is None:
    sys.path.insert(0, str(Path(__file__).resolve().parent / 'examples' / 'lmg_monitor'))
