"""Fixtures for the ROS 2 tests: a private rclpy Context per test module and spin helpers.

The session conftest puts every test run in its own ROS_DOMAIN_ID with localhost-only discovery.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import pytest

rclpy = pytest.importorskip("rclpy", reason="needs rclpy (the ros extra or a sourced ROS 2)")


class Graph:
    """An initialised Context with one SingleThreadedExecutor spinning in a background thread."""

    def __init__(self):
        from rclpy.executors import SingleThreadedExecutor

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._stop = threading.Event()
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # nodes removed mid-wait while a test tears down
                if self._stop.is_set():
                    return

    def node(self, name: str):
        node = rclpy.create_node(name, context=self.context)
        self.add(node)
        return node

    def add(self, node) -> None:
        self.executor.add_node(node)

    def remove(self, node) -> None:
        self.executor.remove_node(node)
        node.destroy_node()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.executor.shutdown(timeout_sec=1)
        self.context.try_shutdown()


@pytest.fixture(scope="module")
def graph():
    g = Graph()
    yield g
    g.close()


def wait_until(condition: Callable[[], bool], timeout: float = 5.0, interval: float = 0.01) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(interval)
    return condition()
