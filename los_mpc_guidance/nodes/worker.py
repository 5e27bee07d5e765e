"""ROS glue for work off the executor: a worker thread and a one-shot timer on the node clock.

:class:`Worker` runs the jobs handed to it, in order, on one daemon thread (a solve must not
hold the executor's thread: the deadline timer has to fire meanwhile); :class:`OneShot` is a
timer that fires once, ``delay`` seconds of the node clock after it is started (``use_sim_time``
honoured; rclpy's timers repeat).
"""

from __future__ import annotations

import queue
import threading
from typing import Any, Callable, Generic, TypeVar

from rclpy.node import Node

T = TypeVar('T')


class Worker(Generic[T]):
    """Calls ``run(job)`` for each :meth:`submit`-ted job on one daemon thread named ``name``."""

    def __init__(self, name: str, run: Callable[[T], bool | None]) -> None:
        self._run = run
        self._q: queue.Queue[tuple[T] | None] = queue.Queue()
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def submit(self, job: T) -> None:
        self._q.put((job,))

    def _loop(self) -> None:
        while True:
            item = self._q.get()
            if item is None or self._run(item[0]) is False:  # run returns False: stop
                return

    def stop(self, timeout_s: float) -> None:
        """Stop after the job under way (a join bounded by ``timeout_s``)."""
        self._q.put(None)
        self._thread.join(timeout=timeout_s)


class OneShot:
    """A timer that fires once; :meth:`start` replaces a pending one."""

    def __init__(self, node: Node) -> None:
        self._node = node
        self._timer: Any = None

    def start(self, delay_s: float, fn: Callable[[], None]) -> None:
        self.cancel()

        def fire() -> None:
            self.cancel()
            fn()
        self._timer = self._node.create_timer(delay_s, fire)

    def cancel(self) -> None:
        if self._timer is not None:
            self._node.destroy_timer(self._timer)
            self._timer = None
