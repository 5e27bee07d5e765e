"""Where the tests find the colcon install of los_mpc_guidance.

Here, ``scripts/setup.sh`` builds it into the repository's ``install/``. In a ROS 2 workspace
(``~/ws/src/los_mpc_guidance``, ``colcon build`` and ``colcon test`` in ``~/ws``) the install is
``~/ws/install/los_mpc_guidance``, which colcon test puts on ``AMENT_PREFIX_PATH``. The
repository's own install wins when both exist.
"""

from __future__ import annotations

import os
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGE = 'los_mpc_guidance'


def install_prefix() -> Path:
    """The install prefix (``<prefix>/lib/los_mpc_guidance/<exe>``); the repository's
    ``install/los_mpc_guidance`` when no install is found (its tests then say so)."""
    own = REPO / 'install' / PACKAGE
    if own.is_dir():
        return own
    for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if p and (Path(p) / 'share/ament_index/resource_index/packages' / PACKAGE).is_file():
            return Path(p)
    return own


PREFIX = install_prefix()
LIB = PREFIX / 'lib' / PACKAGE
