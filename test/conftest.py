"""Shared test set-up: DDS stays on loopback, every test gets its own ROS_DOMAIN_ID and ROS_HOME.

Layers (see README, "Tests"): test/core (ROS-free known answers, closed-loop regression),
test/nodes (in-process rclpy), test/dds (separate processes over real DDS), test/bag (MCAP).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Iterator

import pytest

from los_mpc_guidance.testing.domains import leased_domain

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

REPO = Path(__file__).resolve().parents[1]
INSTALL_LIB = REPO / 'install' / 'los_mpc_guidance' / 'lib' / 'los_mpc_guidance'
CONFIG_DIR = REPO / 'config'

@pytest.fixture
def ros_domain_id() -> Iterator[int]:
    """A ROS_DOMAIN_ID of this test's own, leased for the test's duration (see above); the
    fixtures that start processes on it depend on it, so they are torn down first."""
    with leased_domain() as d:  # the public testing API's lease (los_mpc_guidance.testing)
        yield d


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
