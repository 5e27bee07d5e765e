"""Shared test set-up: DDS stays on loopback, every test gets its own ROS_DOMAIN_ID and ROS_HOME.

Layers (see README, "Tests"): test/core (ROS-free known answers, closed-loop regression),
test/nodes (in-process rclpy), test/dds (separate processes over real DDS), test/bag (MCAP).
"""

from __future__ import annotations

import itertools
import os
import random
from pathlib import Path
from typing import Iterator

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

REPO = Path(__file__).resolve().parents[1]
INSTALL_LIB = REPO / 'install' / 'los_mpc_guidance' / 'lib' / 'los_mpc_guidance'
CONFIG_DIR = REPO / 'config'

# Domain IDs 1..100, starting at a random offset so parallel sessions rarely meet; each test
# takes the next one.
_domains = itertools.cycle(list(range(1, 101)))
for _ in range(random.SystemRandom().randrange(100)):
    next(_domains)


@pytest.fixture
def ros_domain_id() -> int:
    """A ROS_DOMAIN_ID of this test's own."""
    return next(_domains)


@pytest.fixture
def ros_env(tmp_path: Path, ros_domain_id: int) -> Iterator[dict[str, str]]:
    """Environment for child processes: own domain, own ROS_HOME/log dir, loopback discovery."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(ros_domain_id)
    env['ROS_HOME'] = str(tmp_path / 'ros_home')
    env['ROS_LOG_DIR'] = str(tmp_path / 'ros_log')
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['OPENBLAS_NUM_THREADS'] = '1'
    env['PYTHONUNBUFFERED'] = '1'
    yield env
