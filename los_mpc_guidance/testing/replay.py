"""Replay a bag into a private domain while a test runs (public testing API).

``with replaying(bag, domain) as r: ...`` publishes the bag's topics (raw, with their offered
QoS; ``/clock`` from the bag's log time with ``clock_hz``) from a thread of this process, in a
private rclpy context on ``domain``; ``r.wait()`` waits for the end. Leaving the block stops the
replay and joins the thread, also when the test fails.
"""

from __future__ import annotations

import contextlib
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Sequence

from ..bag.reader import Bag, open_bag
from ..tools.bag_replay import ReplayStats
from .stack import Domain


@dataclass
class Replay:
    """A replay under way: :meth:`wait` for its end, :attr:`stats` afterwards."""

    thread: threading.Thread
    stop: threading.Event
    stats: ReplayStats = field(default_factory=ReplayStats)
    error: BaseException | None = None

    @property
    def done(self) -> bool:
        return not self.thread.is_alive()

    def wait(self, timeout: float) -> ReplayStats:
        """Wait (bounded) for the replay to end; re-raises what the replay raised."""
        self.thread.join(timeout)
        if self.thread.is_alive():
            raise TimeoutError(f'the replay did not end within {timeout} s')
        if self.error is not None:
            raise self.error
        return self.stats


@contextlib.contextmanager
def replaying(bag: Bag | Path | str, domain: Domain, *, rate: float = 1.0,
              topics: Sequence[str] | None = None, clock_hz: float = 0.0,
              wait_for_subscribers_s: float = 10.0) -> Iterator[Replay]:
    """Publish ``bag`` into ``domain`` (see the module docstring)."""
    import rclpy
    from rclpy.context import Context

    from ..tools.bag_replay import replay
    b = bag if isinstance(bag, Bag) else open_bag(Path(bag))
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain.domain_id)
    stop = threading.Event()
    handle = Replay(threading.Thread(target=lambda: None), stop)

    def body() -> None:
        try:
            handle.stats = replay(b, rate=rate, topics=topics, clock_hz=clock_hz, context=ctx,
                                  wait_for_subscribers_s=wait_for_subscribers_s,
                                  should_stop=stop.is_set)
        except BaseException as err:  # noqa: BLE001 - handed to the test through wait()
            handle.error = err
    handle.thread = threading.Thread(target=body, name='lmg_replay', daemon=True)
    handle.thread.start()
    try:
        yield handle
    finally:
        stop.set()
        handle.thread.join(10.0)
        rclpy.try_shutdown(context=ctx)
