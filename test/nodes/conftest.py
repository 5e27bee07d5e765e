"""In-process rclpy fixtures: a private Context per test (own domain id), an executor spinning
in a thread, nodes destroyed and the executor joined before the context shuts down."""

from __future__ import annotations

from typing import Iterator

import pytest
import rclpy
from node_helpers import Spinner
from rclpy.context import Context


@pytest.fixture
def ros_context(ros_domain_id: int) -> Iterator[Context]:
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain_id)
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.fixture
def spinner(ros_context: Context) -> Iterator[Spinner]:
    s = Spinner(ros_context)
    yield s
    s.close()
