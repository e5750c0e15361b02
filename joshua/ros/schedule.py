"""When the inference node runs its model and sends: the cycle thread, the chunk queue, the watchdog.

* `CycleScheduler` owns the cycle thread (`joshua-inference`). TIMER mode: a timing loop at
  `control_rate_hz`; ticks lost to an overrun are counted (`missed_ticks`), not caught up; a tick
  drains one queued action if there is one, else runs a cycle. ON_MESSAGE mode: the thread spins
  its own executor with an internal node, `<name>_cycle`, that owns only the trigger subscription,
  and the cycle runs inline in that callback (no thread hand-off between the trigger and the
  model; triggers that arrive while a cycle runs wait in the depth-1 queue, so the next cycle uses
  the newest inputs); a queued chunk drains on a timer of that executor. In both modes `RateCap`
  holds cycles and drains to `control_rate_hz`, and `max_cycles` ends the run. A crash of the
  thread stops all commands (`on_crash`).
* `ChunkQueue` holds what is left of the last chunk. A new chunk replaces it (what is left of the
  old one is counted as `chunk_actions_discarded`: it was planned from older observations), and an
  action whose observation is older than `max_chunk_age_ms` is dropped with the rest of the queue.
* `ModelWatchdog` times the model call in flight: past `model_deadline_ms` (ten times that for the
  first call) it is reported at once from the diagnostics thread, and its late result is dropped.
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from joshua.ros.cycle import CycleStats
from joshua.ros.executors import make_executor
from joshua.ros.guard import RateCap
from joshua.ros.sync import LatestCache

log = logging.getLogger("joshua.ros.inference")

WATCHDOG_PERIOD_S = 0.05  # how often the hung-model watchdog looks at the call in flight
# The first model call also pays for lazy initialisation (weights to the device, CUDA graph capture,
# kernel autotuning), so its deadline is this many times model_deadline_ms.
FIRST_CALL_DEADLINE_FACTOR = 10.0


class ChunkQueue:
    """The rest of the last action chunk, drained one action per control period. Thread-safe."""

    def __init__(self, stats: CycleStats, max_age_s: float, clock: Callable[[], float]):
        self._stats = stats
        self.max_age_s = max_age_s
        self._now = clock
        self._lock = threading.Lock()
        self._actions: collections.deque[np.ndarray] = collections.deque()
        self._observed_at = 0.0  # node-clock time of the observation the queued chunk came from

    def __len__(self) -> int:
        with self._lock:
            return len(self._actions)

    def replace(self, actions: np.ndarray, observed_at: float) -> None:
        """A new chunk's remaining actions; what was left of the previous chunk is discarded."""
        with self._lock:
            self._stats.chunk_actions_discarded += len(self._actions)
            self._actions = collections.deque(actions)
            self._observed_at = observed_at

    def discard(self) -> None:
        """The node stopped commanding: drop the queue (counted as discarded)."""
        with self._lock:
            if self._actions:
                self._stats.chunk_actions_discarded += len(self._actions)
                self._actions.clear()

    def clear(self) -> None:
        with self._lock:
            self._actions.clear()

    def pop(self) -> np.ndarray | None:
        """The next action; None when the queue is empty or its observation is too old to act on
        now (the queue is dropped then, counted as expired, and the next tick runs the model)."""
        with self._lock:
            if not self._actions:
                return None
            if self.max_age_s and self._now() - self._observed_at > self.max_age_s:
                expired = len(self._actions)
                self._actions.clear()
            else:
                return self._actions.popleft()
        self._stats.chunk_actions_expired += expired
        self._stats.skip(f"chunk expired (observation older than max_chunk_age_ms {self.max_age_s * 1e3:.0f})")
        return None


class ModelWatchdog:
    """Deadline of the model call in flight. `check` runs on a timer; the cycle brackets each call
    with `begin` / `end` and asks `returned_late` once the output is known to be usable."""

    def __init__(self, deadline_s: float, stats: CycleStats, on_hung: Callable[[str], None]):
        self.deadline_s = deadline_s
        self._stats = stats
        self._on_hung = on_hung
        self.started: float | None = None  # monotonic start of the call in flight
        self.hung = False  # the call in flight passed the deadline (counted once)
        self._returned = 0  # calls that came back (the first one gets a longer deadline)
        self._last: tuple[float, float] = (0.0, 0.0)  # (start, deadline) of the last call

    def deadline(self) -> float:
        """Seconds the call in flight may take (0: no deadline)."""
        return self.deadline_s * (FIRST_CALL_DEADLINE_FACTOR if self._returned == 0 else 1.0)

    def begin(self) -> None:
        self.hung = False
        self.started = time.monotonic()

    def end(self) -> None:
        deadline = self.deadline()
        started, self.started = self.started, None
        self._returned += 1
        self._last = (started, deadline)

    def returned_late(self) -> float:
        """The deadline (s) the last call missed, counted as a timeout unless `check` already did;
        0.0 when it returned in time or there is no deadline."""
        started, deadline = self._last
        if not deadline or time.monotonic() - started <= deadline:
            return 0.0
        if not self.hung:
            self._stats.model_timeouts += 1
        return deadline

    def overdue(self) -> bool:
        """A call is in flight and past its deadline right now."""
        started = self.started
        return started is not None and bool(self.deadline_s) and time.monotonic() - started > self.deadline()

    def check(self) -> None:
        """Diagnostics thread: a model call past its deadline is reported at once, as ERROR."""
        if self.hung or not self.overdue():
            return
        self.hung = True
        self._stats.model_timeouts += 1
        self._on_hung(f"model hung: no result within {self.deadline() * 1e3:.0f} ms (model_deadline_ms); no commands")

    def finish(self) -> None:
        """At stop: a call still hung is a timeout too (if `check` had not counted it yet)."""
        if self.overdue() and not self.hung:
            self._stats.model_timeouts += 1


class CycleScheduler:
    """Runs `cycle(trigger_stamp) -> sent` and `drain()` on the cycle thread, at most at the control rate."""

    def __init__(
        self,
        *,
        node_name: str,
        context: Any,
        on_message: bool,
        trigger_topic: str,
        cache: LatestCache,
        queue: ChunkQueue,
        period_s: float,
        max_cycles: int,
        stats: CycleStats,
        cycle: Callable[[float | None], bool],
        drain: Callable[[], None],
        on_crash: Callable[[BaseException], None],
    ):
        self.on_message = on_message
        self.trigger_topic = trigger_topic
        self.period_s = period_s
        self.max_cycles = int(max_cycles)
        self.rate_cap = RateCap(1.0 / period_s)
        self._context = context
        self._cache = cache
        self._queue = queue
        self._stats = stats
        self._cycle = cycle
        self._drain = drain
        self._on_crash = on_crash
        self.stopping = threading.Event()
        self.done = threading.Event()  # set when max_cycles is reached or the node stops
        self.thread: threading.Thread | None = None
        self._last_trigger_count = 0
        # ON_MESSAGE: the trigger topic is subscribed by a second, internal node spun by the cycle
        # thread's own executor, and its callback runs the cycle inline (no thread hand-off, so the
        # latency is the echo's plus the model's); the other inputs stay on the main node.
        self.cycle_node = None
        self._executor = None
        self._drain_timer = None
        if on_message:
            import rclpy

            self.cycle_node = rclpy.create_node(f"{node_name}_cycle", context=context)

    # -- ON_MESSAGE ----------------------------------------------------------------------------

    def trigger(self, store: Callable[[Any], None]) -> Callable[[Any], None]:
        """The trigger subscription's callback: `store` the message, then run a cycle on it."""

        def on_trigger(msg) -> None:
            store(msg)  # decode + cache (or reject)
            if self.stopping.is_set() or self.done.is_set():
                return
            entry = self._cache.get(self.trigger_topic)
            if entry is None or entry.count == self._last_trigger_count:
                return  # the message was rejected: nothing new to act on
            self._last_trigger_count = entry.count
            if self._reached_max():
                return
            if not self._admit():
                return  # a trigger flood: control_rate_hz caps the cycles, the newest inputs wait
            if self._cycle(entry.stamp):
                self._arm_drain()

        return on_trigger

    def _arm_drain(self) -> None:
        """ON_MESSAGE with a queued chunk: drain it at the control rate on the cycle executor."""
        if self.cycle_node is None or not len(self._queue):
            return
        if self._drain_timer is None:
            self._drain_timer = self.cycle_node.create_timer(self.period_s, self._on_drain_timer)
        else:
            self._drain_timer.reset()

    def _on_drain_timer(self) -> None:
        if self.stopping.is_set() or not len(self._queue):
            self._drain_timer.cancel()
            return
        if self._admit():
            self._drain()

    def _admit(self) -> bool:
        """The publish-rate cap: False (counted) when this cycle / drain would exceed control_rate_hz."""
        if self.rate_cap.admit(time.monotonic()):
            return True
        self._stats.rate_capped += 1
        return False

    def _reached_max(self) -> bool:
        if self.max_cycles and self._stats.cycles >= self.max_cycles:
            self.done.set()
            return True
        return False

    # -- the thread ----------------------------------------------------------------------------

    def start(self) -> None:
        if self.thread is not None:
            return
        if self.cycle_node is not None:
            self._executor = make_executor(self._context)
            self._executor.add_node(self.cycle_node)
            target = self._spin_cycle
        else:
            target = self._run
        self.thread = threading.Thread(target=target, name="joshua-inference", daemon=True)
        self.thread.start()

    def stop(self, timeout_s: float = 1.0) -> None:
        """Stop the thread; waits up to timeout_s for a model call in flight."""
        self.stopping.set()
        if self._executor is not None:
            self._executor.wake()
        if self.thread is not None and self.thread is not threading.current_thread():
            self.thread.join(timeout_s)
            if self.thread.is_alive():
                log.warning("inference thread still busy in the model after %.1f s; leaving it", timeout_s)
            elif self._executor is not None:
                self._executor.shutdown(timeout_sec=0.5)
                self._executor = None

    def destroy(self) -> None:
        if self.cycle_node is not None:
            self.cycle_node.destroy_node()
            self.cycle_node = None

    def _run(self) -> None:
        try:
            self._run_timer()
        except BaseException as err:  # a bug here must be loud (ERROR diagnostic, exit code), never hang
            self._crashed(err)
        finally:
            self.done.set()

    def _spin_cycle(self) -> None:
        try:
            while not self.stopping.is_set() and not self.done.is_set():
                self._executor.spin_once(timeout_sec=0.1)
        except BaseException as err:
            if not self.stopping.is_set():
                self._crashed(err)
        finally:
            self.done.set()

    def _crashed(self, err: BaseException) -> None:
        self._queue.clear()
        self._on_crash(err)

    def _run_timer(self) -> None:
        period = self.period_s
        next_tick = time.monotonic()
        while not self.stopping.is_set():
            delay = next_tick - time.monotonic()
            if delay > 0 and self.stopping.wait(delay):
                break
            behind = time.monotonic() - next_tick
            if behind > period:  # the previous cycle overran: those ticks are lost, not caught up
                missed = int(behind // period)
                self._stats.missed_ticks += missed
                next_tick += missed * period
            next_tick += period
            if len(self._queue):
                if self._admit():
                    self._drain()
            else:
                if self._reached_max():
                    break
                if self._admit():
                    self._cycle(None)
