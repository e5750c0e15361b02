"""The inference node's health: its state, the last problem, throttled log lines and `/diagnostics`.

Every reason the node sends nothing (stale inputs, a model error or timeout, a refused output) goes
through `NodeDiagnostics.problem`: it sets the state the 1 Hz `diagnostic_msgs/DiagnosticArray`
reports (WARN while skipping, ERROR for a model error, a hung model or a crash), logs the reason at
most once per `Throttle` period (saying how many were held back), and publishes at once when the
reason changes, so a monitor hears of a new problem without waiting for the next tick.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from joshua.proto import joshua_pb2
from joshua.ros.cycle import CycleStats

log = logging.getLogger("joshua.ros.inference")

DIAGNOSTICS_TOPIC = "/diagnostics"
DIAGNOSTICS_WINDOW = 1_000  # cycles the 1 Hz diagnostics percentiles cover


class Throttle:
    """At most one log line per key per `period_s`; says how many were held back in between."""

    def __init__(self, period_s: float = 2.0):
        self.period_s = period_s
        self._last: dict[str, float] = {}
        self._held: dict[str, int] = {}
        self._lock = threading.Lock()

    def __call__(self, key: str) -> int | None:
        """None: stay quiet. Otherwise the number of suppressed occurrences since the last line."""
        now = time.monotonic()
        with self._lock:
            last = self._last.get(key)
            if last is not None and now - last < self.period_s:
                self._held[key] = self._held.get(key, 0) + 1
                return None
            self._last[key] = now
            return self._held.pop(key, 0)


class NodeDiagnostics:
    """State (starting | running | skipping | error | stopped), last problem, and the status message.

    `settings()` adds the node's own values to the counters (queued actions, the guard's limits);
    `hung_now()` turns the status ERROR while a model call is past its deadline, whatever the last
    cycle said. `group` is the callback group of the 1 Hz timer; the watchdog shares it.
    """

    def __init__(
        self,
        node: Any,
        *,
        status_name: str,
        hardware_id: str,
        stats: CycleStats,
        throttle: Throttle,
        enable_control: bool,
        settings: Callable[[], dict[str, Any]],
        hung_now: Callable[[], bool],
    ):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.callback_groups import MutuallyExclusiveCallbackGroup

        self._node = node
        self._status_name = status_name
        self._hardware_id = hardware_id
        self._stats = stats
        self._throttle = throttle
        self._enable_control = enable_control
        self._settings = settings
        self._hung_now = hung_now
        self.state = "starting"
        self.last_problem = ""
        self.group = MutuallyExclusiveCallbackGroup()
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._timer = node.create_timer(1.0, self.publish, callback_group=self.group)

    def problem(
        self, reason: str, level: str = "warning", detail: Any = None, exc: BaseException | None = None
    ) -> None:
        """Nothing is sent this cycle, for `reason`: set the state, log (throttled), tell /diagnostics."""
        changed = reason != self.last_problem
        self.last_problem = reason
        self.state = "error" if level == "error" else "skipping"
        held = self._throttle(f"problem:{reason}")
        if held is not None:
            more = f" (+{held} more)" if held else ""
            extra = (
                f" ages_ms={ {k: round(v, 1) for k, v in detail.items()} }"
                if isinstance(detail, dict)
                else ""
            )
            if exc is not None:
                log.error(
                    "cycle %d: %s: %s%s",
                    self._stats.cycles,
                    reason,
                    exc,
                    more,
                    exc_info=exc if not held else None,
                )
            elif "no message yet" in reason:
                log.info("cycle skipped, no motion: %s%s", reason, more)
            else:
                log.warning("cycle skipped, no motion: %s%s%s", reason, extra, more)
        if changed:
            self.publish()

    def running(self) -> None:
        """A cycle sent its command: the problem, if there was one, is over."""
        if self.state != "running":
            log.info("inputs fresh again: cycling")
        self.state = "running"
        self.last_problem = ""

    def crashed(self, fatal: str) -> None:
        self.state = "error"
        self.last_problem = fatal
        self.publish()

    def stopped(self) -> None:
        if self.state != "error":
            self.state = "stopped"

    def publish(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        level = {
            "running": DiagnosticStatus.OK,
            "starting": DiagnosticStatus.OK,
            "stopped": DiagnosticStatus.OK,
        }.get(self.state, DiagnosticStatus.ERROR if self.state == "error" else DiagnosticStatus.WARN)
        if self._hung_now():
            level = DiagnosticStatus.ERROR  # hung right now, whatever the last cycle said
        stats = self._stats
        counters = {
            "cycles": stats.cycles,
            "actions": stats.actions_published,
            "skipped": stats.skipped,
            "stale_inputs": stats.stale_inputs,
            "stale_after_inference": stats.stale_after_inference,
            "rejected_messages": stats.rejected_messages,
            "bad_outputs": stats.bad_outputs,
            "dropped_nonfinite": stats.dropped_nonfinite,
            "model_errors": stats.model_errors,
            "model_timeouts": stats.model_timeouts,
            "step_limited": stats.step_limited,
            "position_clipped": stats.position_clipped,
            "max_step": round(stats.max_step, 6),
            "rate_capped": stats.rate_capped,
            "chunk_actions_expired": stats.chunk_actions_expired,
            "missed_ticks": stats.missed_ticks,
            **self._settings(),
        }
        recent = np.fromiter(itertools.islice(reversed(stats.latencies), DIAGNOSTICS_WINDOW), dtype=float)
        if recent.size:
            counters["latency_p50_ms"] = round(float(np.percentile(recent, 50)) * 1e3, 4)
            counters["latency_p99_ms"] = round(float(np.percentile(recent, 99)) * 1e3, 4)
        values = [KeyValue(key=k, value=str(v)) for k, v in counters.items()]
        values += [KeyValue(key=f"skipped: {r}", value=str(c)) for r, c in stats.skip_reasons.items()]
        values.append(KeyValue(key="enable_control", value=str(self._enable_control).lower()))
        status = DiagnosticStatus(
            level=level,
            name=self._status_name,
            message=self.last_problem or self.state,
            hardware_id=self._hardware_id,
            values=values,
        )
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self._node.get_clock().now().to_msg()
        with contextlib.suppress(Exception):  # the context may be shutting down
            self._pub.publish(msg)


def log_guard_settings(
    config: joshua_pb2.SystemConfig, max_age_s: float, chunk_age_s: float, deadline_s: float
) -> None:
    """Say at start which of the guard's checks this config turned off, and what that means."""
    from joshua.config.validate import DEFAULT_MAX_INPUT_AGE_MS

    mc = config.ai.model
    if not max_age_s:
        log.warning(
            "ai.model.max_input_age_ms = 0: input freshness is NOT checked; the node acts on inputs "
            "of any age (a stalled camera or driver keeps the robot moving). Default: %.0f ms",
            DEFAULT_MAX_INPUT_AGE_MS,
        )
    if not chunk_age_s:
        log.warning("ai.model.max_chunk_age_ms = 0: queued chunk actions are sent however old their observation")
    if not deadline_s:
        log.warning("ai.model.model_deadline_ms = 0: a hung model is not reported")
    if mc.enable_control:
        free = [j.name for j in config.robot.joints if j.max_velocity <= 0]
        if free:
            log.warning(
                "robot.joints %s have no max_velocity: their commands are not step-limited "
                "(set max_velocity, rad/s or m/s, to bound every step to max_velocity / control_rate_hz)",
                free,
            )
    log.info(
        "guard: max_input_age_ms %g, max_chunk_age_ms %g, model_deadline_ms %g, rate cap %g Hz",
        max_age_s * 1e3, chunk_age_s * 1e3, deadline_s * 1e3, mc.control_rate_hz or 30.0,
    )
