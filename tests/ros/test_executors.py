"""The executor the node spins on: EventsExecutor by default, the Python one on request, and a
spin loop that delivers messages, idles without burning a core and stops when told."""

from __future__ import annotations

import threading
import time

import pytest

from joshua.ros.executors import executor_kind, make_executor, spin_until

rclpy = pytest.importorskip("rclpy", reason="needs rclpy (the ros extra or a sourced ROS 2)")
pytestmark = pytest.mark.ros


def test_the_env_var_picks_the_executor(monkeypatch):
    from rclpy.executors import SingleThreadedExecutor

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        monkeypatch.delenv("JOSHUA_ROS_EXECUTOR", raising=False)
        assert executor_kind() == "events"
        assert type(make_executor(context)).__name__ == "EventsExecutor"
        monkeypatch.setenv("JOSHUA_ROS_EXECUTOR", "single")
        assert isinstance(make_executor(context), SingleThreadedExecutor)
        monkeypatch.setenv("JOSHUA_ROS_EXECUTOR", "multi")
        with pytest.raises(ValueError, match="JOSHUA_ROS_EXECUTOR='multi': allowed events, single"):
            make_executor(context)
    finally:
        context.try_shutdown()


def test_spin_until_delivers_idles_and_stops(monkeypatch):
    from std_msgs.msg import String

    monkeypatch.delenv("JOSHUA_ROS_EXECUTOR", raising=False)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("executor_test", context=context)
    got: list[str] = []
    node.create_subscription(String, "/executor_test", lambda m: got.append(m.data), 10)
    pub = node.create_publisher(String, "/executor_test", 10)
    executor = make_executor(context)
    executor.add_node(node)
    stop = threading.Event()
    spinner = threading.Thread(target=spin_until, args=(executor, stop, 0.05), daemon=True)
    spinner.start()
    try:
        deadline = time.monotonic() + 10
        while not got and time.monotonic() < deadline:
            pub.publish(String(data="hello"))
            time.sleep(0.05)
        assert got and got[0] == "hello"
        # the spinner thread's own CPU time: the process's would count whatever else the test
        # worker's earlier tests left running
        clock = time.pthread_getcpuclockid(spinner.ident)
        before = time.clock_gettime(clock)
        time.sleep(1.0)
        cpu = time.clock_gettime(clock) - before
        assert cpu < 0.3, f"idle spinning used {cpu:.2f} s of CPU in 1 s"
        started = time.monotonic()
        stop.set()
        executor.wake()
        spinner.join(2.0)
        assert not spinner.is_alive() and time.monotonic() - started < 0.5
    finally:
        stop.set()
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        context.try_shutdown()
