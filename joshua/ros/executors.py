"""Which rclpy executor spins our nodes.

rclpy's Python executors rebuild a wait set and walk every entity in Python on each wake-up
(~0.1–0.3 ms of GIL per message), and `MultiThreadedExecutor` busy-polls while a callback runs.
The `EventsExecutor` (rclpy.experimental, C++ event queue, shipped in the Jazzy wheels) dispatches
each message without that walk. `JOSHUA_ROS_EXECUTOR=single` falls back to the
`SingleThreadedExecutor`, e.g. to compare the two or if the experimental executor misbehaves.
"""

from __future__ import annotations

import logging
import os
from typing import Any

log = logging.getLogger(__name__)
EXECUTORS = ("events", "single")


def executor_kind() -> str:
    kind = os.environ.get("JOSHUA_ROS_EXECUTOR", "events").strip().lower() or "events"
    if kind not in EXECUTORS:
        raise ValueError(f"JOSHUA_ROS_EXECUTOR={kind!r}: allowed {', '.join(EXECUTORS)}")
    return kind


def make_executor(context: Any = None) -> Any:
    """A single-threaded executor for `context` (the default context when None)."""
    if executor_kind() == "events":
        try:
            from rclpy.experimental.events_executor import EventsExecutor
        except ImportError:  # an older system rclpy: the Python executor is the one there is
            log.debug("rclpy has no EventsExecutor; using SingleThreadedExecutor")
        else:
            return EventsExecutor(context=context)
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor(context=context)


def spin_until(executor: Any, stop: Any, period_s: float = 0.1) -> None:
    """Spin until `stop` (a threading.Event) is set or the context shuts down.

    A loop of `spin_once(timeout)` rather than `spin()`: the EventsExecutor's `spin()` polls
    without sleeping (a whole core while idle) and does not return on `shutdown()` from another
    thread; `spin_once` sleeps in its wait and returns after at most `period_s`.
    """
    context = executor.context
    while not stop.is_set() and context.ok():
        executor.spin_once(timeout_sec=period_s)
