"""``mcap_recorder``: records topics into a rosbag2 Jazzy bag (MCAP storage), like
``ros2 bag record -s mcap``.

What it records, when a topic is complete, how it batches, what it announces on
``stack/ready`` and when the bag starts late: :mod:`los_mpc_guidance.bag.recording` (ROS-free,
with the details); the subscriptions and their QoS: :mod:`.recorder_io`. Subscriptions are raw
(the CDR bytes as received, keep-last ``qos_depth``); the graph is polled every
``discovery_period_s``; SIGINT/SIGTERM finish the bag (summary + metadata.yaml). Parameters
are bare names (``topics``, ``all``, ... :class:`~los_mpc_guidance.bag.recording.
RecorderConfig`), all read-only. A bad parameter exits :data:`EXIT_BAD_PARAMETERS` (2); a bag
that cannot be created or written (``disk full at t = T s: ...``) :data:`EXIT_BAG_UNWRITABLE`
(5), and ``scripts/run_stack.sh`` then stops the stack (docs/running.md).
"""

from __future__ import annotations

import sys
import time
from typing import Any, Callable, Sequence

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Float64, String

from .. import contract
from ..bag.recording import (  # noqa: F401  (the recorder's names, also from here)
    CONTRACT_TYPES, DEFAULT_EXCLUDE, DEFAULT_TOPICS, EXIT_BAD_PARAMETERS, EXIT_BAG_UNWRITABLE,
    FULL_DISCOVERY_S, LATE_START_S, READY_NAME, WRITE_BATCH, Announcement, BagUnwritable,
    DiscoverySchedule, RecorderConfig, Recording, TopicFilter, discovery_action,
    finished_line, log_seconds, readiness, unwritable_line)
from .common import run_node
from .params import NodeParameters
from .recorder_io import (READY_PUB_QOS, RECORDER, Subscriptions, exit_code,  # noqa: F401
                          message_class, qos_to_dict, subscription_qos)

class McapRecorder(Node):
    """The recorder node (see the module docstring). :meth:`close` (also at
    :meth:`destroy_node`) finishes the bag."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(READY_NAME, **kwargs)
        self._params = NodeParameters(self, [RECORDER], lambda get: get(RECORDER),
                                      cli_args=kwargs.get('cli_args'))
        #: every refused live parameter change logged (all are read-only); use_sim_time too
        self.refusals = self._params.refusals
        cfg = self.config = self._params.config
        self.bag_dir = cfg.bag_dir()
        self._writer = cfg.writer(self.bag_dir)
        res = self.resolve_topic_name
        self._wanted = {res(t) for t in cfg.topics}
        self._writer.open()
        self._want = TopicFilter(cfg.all, frozenset(self._wanted),
                                 frozenset(res(t) for t in cfg.exclude))
        self._writer.custom_data.update(self._want.audit_keys())
        log = self.get_logger()
        self._rec = Recording(
            self._writer.custom_data, [res(t) for t in contract.PROGRESS_TOPICS
                                       if res(t) in self._wanted],
            bool(self.get_parameter('use_sim_time').value),
            lambda: self.get_clock().now().nanoseconds, max(0.5, 2 * cfg.discovery_period_s),
            log.warning, lambda text: log.warning(text, throttle_duration_sec=2.0))
        self._recorded, self._batch = self._rec.recorded, self._rec.batch
        self._late = self._rec.late
        self._progress_pub = self.create_publisher(Float64, contract.RECORDED_UP_TO, 10)
        self._subs = Subscriptions(self, self._writer, self._recorded, cfg.qos_depth,
                                   self._callback_for, self._lost_callback_for)
        self._closed = False
        self.write_errors = 0  # messages that could not be written (I/O errors)
        self._last_log_ns: int | None = None  # the log time of the latest message written
        self._announced = Announcement()
        self.ready = False
        self.matched: tuple[str, ...] = ()
        self._ready_topic = res(contract.READY)
        self._ready_pub = self.create_publisher(String, contract.READY, READY_PUB_QOS)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._schedule = DiscoverySchedule(cfg.discovery_period_s)
        self.create_timer(cfg.discovery_period_s, self._discovery_tick, clock=steady)
        self.create_timer(min(0.1, cfg.chunk_interval_s / 2), self._flush_timer, clock=steady)
        if not cfg.all:  # the wanted contract topics now, with their known types
            known = {res(k): v for k, v in CONTRACT_TYPES.items()}
            for topic in sorted(t for t in self._wanted if t in known):
                self._subs.subscribe(topic, known[topic], [])
        self._discover()
        what = 'all topics' if cfg.all else ', '.join(sorted(self._wanted))
        self.get_logger().info(f'recording {what} into {self.bag_dir}')

    late_start = property(lambda self: self._late.why, doc='why the bag starts late, or None')
    late_start_s = property(lambda self: self._late.at_s)
    discovery_ticks = property(lambda self: self._schedule.ticks)
    full_discoveries = property(lambda self: self._schedule.full)

    # -- discovery ------------------------------------------------------------------------
    def _fingerprint(self) -> tuple[Any, ...]:
        return self._subs.fingerprint(self._want, self._wanted)

    def _discovery_tick(self) -> None:
        if self._closed:
            return
        if self._schedule.tick() and self._fingerprint() == self._schedule.seen:
            self._late.run(self._recorded, time.monotonic())
            return
        self._discover()

    def _discover(self) -> None:
        if self._closed:
            return
        # taken before the queries: a change while they run shows at the next tick
        self._schedule.full_discovery(self._fingerprint())
        graph: dict[str, list[Any]] = {}
        for topic, types in self.get_topic_names_and_types():
            if not self._want(topic) or topic in self._subs.skipped or not types:
                continue
            rec = self._recorded.get(topic)
            action = discovery_action(types, rec)
            if action == 'several':
                self._subs.skip(topic, f'not recording {topic}: several types {types}')
                continue
            infos = self._subs.publishers(topic)
            if not infos:
                continue
            graph[topic] = infos
            offered = [i.qos_profile for i in infos]
            if action == 'subscribe':
                self._subs.subscribe(topic, types[0], offered)
            elif action == 'mismatch':
                self._subs.skip(topic, f'{topic} is published as {types[0]}, recording it as '
                                f'{rec.typename}: later messages may not decode')  # type: ignore
            else:
                self._subs.check(rec, offered)  # type: ignore[arg-type]
            if topic in self._recorded:
                self._recorded[topic].set_publishers(len(infos))
        self._subs.finish(graph)
        self._update_ready(graph)
        self._late.run(self._recorded, time.monotonic())
        self._schedule.settled = self.ready and all(r.old_sub is None
                                                    for r in self._recorded.values())

    def _update_ready(self, graph: dict[str, list[Any]]) -> None:
        """Announce on ``stack/ready`` when readiness or the matched nodes change."""
        ready, matched, waiting = readiness({t: [i.node_name for i in infos]
                                             for t, infos in graph.items()},
                                            self._subs.matched, self._ready_topic)
        changed, became_ready = self._announced.update(ready, matched)
        if not changed:
            return
        self.ready, self.matched = ready, matched
        self._ready_pub.publish(String(data=contract.format_ready(READY_NAME, ready, matched)))
        if became_ready:
            self.get_logger().info(f'ready: every publisher of {len(graph)} topics matched '
                                   f'(nodes: {", ".join(matched) or "none yet"})')
        elif not ready:
            self.get_logger().info(f'waiting for matches on {", ".join(sorted(waiting))}')

    # -- messages -------------------------------------------------------------------------
    def _lost_callback_for(self, topic: str) -> Callable[[Any], None]:
        return lambda status: self._rec.dds_lost(topic, int(getattr(status,
                                                                    'total_count_change', 0)))

    def _callback_for(self, topic: str) -> Callable[[bytes, Any], None]:
        def on_message(data: bytes, info: Any) -> None:
            if self._closed:
                return
            rec = self._recorded[topic]
            if not rec.in_bag:   # first message before discovery saw the publisher
                self._subs.add_to_bag(rec, self._subs.offered(topic))
            if self._rec.receive(rec, data, info if isinstance(info, dict) else {},
                                 time.monotonic()):
                self._write_batch()
        return on_message

    def _write_batch(self) -> None:
        """Hand the messages received since the last batch to the bag writer, then report
        progress for them (``stack/recorded`` says what the writer holds)."""
        batch = self._batch.take()
        if not batch:
            return
        try:
            self._writer.write_many(batch)
        except OSError as err:   # disk full, file removed: the bag cannot hold the run
            self._unwritable(err, f'cannot write {batch[-1][0]} to {self.bag_dir}', batch[-1][1])
        self._last_log_ns = batch[-1][1]
        up_to = self._batch.written()
        if up_to is not None:
            self._progress_pub.publish(Float64(data=up_to))

    def _flush_timer(self) -> None:
        if not self._closed:
            self._write_batch()
            try:
                self._writer.flush_if_older()
            except OSError as err:
                self._unwritable(err, f'cannot write a chunk to {self.bag_dir}',
                                 self._last_log_ns)

    def _unwritable(self, err: OSError, what: str, log_ns: int | None) -> None:
        """The bag cannot be written: a run recorded in part is not a recorded run, so the
        recorder ends (``run_stack.sh`` sees its exit code and stops the stack)."""
        self.write_errors += 1
        line = unwritable_line(log_seconds(log_ns), err, what)
        self.get_logger().error(line)
        raise BagUnwritable(line)

    counts = property(lambda self: self._rec.counts, doc='messages recorded per topic')
    lost = property(lambda self: self._rec.lost, doc='messages lost per topic (Recording.lost)')

    def close(self) -> None:
        """Finish the bag (summary, Statistics, metadata.yaml). Idempotent."""
        if self._closed:
            return
        self._late.run(self._recorded, time.monotonic(), force=True)
        self._closed = True
        try:
            try:
                self._write_batch()
            except BagUnwritable:
                pass              # logged; the bag keeps what was written before
            self._writer.close()
        except OSError as err:
            print(f'[mcap_recorder] cannot finish {self.bag_dir}: {err} (los_mpc_bag recover '
                  'rebuilds what was written)', file=sys.stderr, flush=True)
        text = finished_line(self.bag_dir, sum(self.counts.values()), len(self._recorded),
                             self.lost, self.late_start)
        if self.context.ok():
            self.get_logger().info(text)
        else:  # after SIGINT/SIGTERM the context is shut down: /rosout is gone
            print(f'[mcap_recorder] {text}', file=sys.stderr, flush=True)

    def destroy_node(self) -> None:
        if hasattr(self, '_closed'):   # (constructed)
            self.close()
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """Jazzy main(): init, construct, spin; SIGINT/SIGTERM finish the bag."""
    return run_node(McapRecorder, READY_NAME, list(args) if args is not None else None,
                    exit_code)


if __name__ == '__main__':
    sys.exit(main())
