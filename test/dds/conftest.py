"""Fixtures of the DDS tests: processes killed at teardown, an observer in a private context on
the test's own domain (the children get the same one through ``ros_env``)."""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

import pytest
import rclpy
from dds_helpers import Processes, Spin
from rclpy.context import Context


@pytest.fixture
def procs(ros_env: dict[str, str], tmp_path: Path) -> Iterator[Processes]:
    p = Processes(ros_env, tmp_path / 'logs')
    yield p
    p.close()


@pytest.fixture
def spin(ros_domain_id: int) -> Iterator[Spin]:
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain_id)
    s = Spin(ctx)
    yield s
    s.close()
    rclpy.try_shutdown(context=ctx)
