"""The fuzzer's own executor thread (``los_mpc_fuzz``): its publishers, with event handlers in
the executor's wait set, are created and destroyed while the thread spins. A loaded run
(2026-12-17) destroyed one while ``spin_once`` built its wait set: ``InvalidHandle`` killed the
thread, every check stopped, and the fuzzer waited 9 minutes for odometry it no longer took.
Now the thread is paused around those calls, and an exception out of ``spin_once`` is recorded
(reported as a crash of the fuzz) instead of ending the thread.

The race itself is rare (2000 unguarded create/destroy cycles on an idle machine raised none),
so the first test is the fuzzer's pattern under the gate, not a reproduction; the second fails
without the change (the thread died on the first exception)."""

from __future__ import annotations

import threading
import time

import pytest
from rclpy.context import Context
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from std_msgs.msg import Float64

from los_mpc_guidance.tools.fuzz import _spin, _SpinGate

pytestmark = pytest.mark.ros


def _wait(cond, timeout: float) -> bool:  # type: ignore[no-untyped-def]
    end = time.monotonic() + timeout
    while not cond() and time.monotonic() < end:
        time.sleep(0.01)
    return bool(cond())


def test_publishers_come_and_go_while_the_fuzzer_spins(ros_context: Context) -> None:
    node = Node('fuzz_spin_test', context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    got: list[float] = []
    node.create_subscription(Float64, 'probe', lambda m: got.append(m.data), 100)
    probe = node.create_publisher(Float64, 'probe', 100)
    state = {'done': False, 'spin_errors': []}
    gate = _SpinGate()
    t = threading.Thread(target=lambda: _spin(ex, ros_context, state, gate), daemon=True)
    t.start()
    try:
        quiet = PublisherEventCallbacks(incompatible_qos=lambda _e: None)
        for _ in range(200):  # as the fuzzer's phases do, many times
            with gate.paused():
                p = node.create_publisher(Float64, 'fuzzed', qos_profile_sensor_data,
                                          event_callbacks=quiet)
            p.publish(Float64(data=1.0))
            with gate.paused():
                node.destroy_publisher(p)
        assert state['spin_errors'] == [] and t.is_alive()
        # and the executor still takes messages
        assert _wait(lambda: probe.get_subscription_count() > 0, 10.0)
        probe.publish(Float64(data=42.0))
        assert _wait(lambda: 42.0 in got, 10.0), got
    finally:
        state['done'] = True
        t.join(5.0)
        ex.shutdown()
        node.destroy_node()


def test_a_raising_callback_is_recorded_and_the_spinning_goes_on(ros_context: Context) -> None:
    node = Node('fuzz_spin_raise', context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    got: list[float] = []

    def on_msg(m: Float64) -> None:
        if m.data < 0.0:
            raise ValueError(f'a check with a bug ({m.data})')
        got.append(m.data)
    node.create_subscription(Float64, 'probe', on_msg, 100)
    pub = node.create_publisher(Float64, 'probe', 100)
    state = {'done': False, 'spin_errors': []}
    t = threading.Thread(target=lambda: _spin(ex, ros_context, state, _SpinGate()), daemon=True)
    t.start()
    try:
        assert _wait(lambda: pub.get_subscription_count() > 0, 10.0)
        pub.publish(Float64(data=-1.0))
        assert _wait(lambda: bool(state['spin_errors']), 10.0)
        pub.publish(Float64(data=2.0))
        assert _wait(lambda: 2.0 in got, 10.0), got
        assert t.is_alive()
        assert state['spin_errors'] == ['ValueError: a check with a bug (-1.0)']
    finally:
        state['done'] = True
        t.join(5.0)
        ex.shutdown()
        node.destroy_node()
