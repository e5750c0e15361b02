"""The generic ROS 2 inference node: any registered model, configured only by SystemConfig.

    python infer.py model=random_noise robot=sim_arm            # Hydra
    python infer.py --config conf/presets/sim_random_noise.pbtxt

Threads (nothing here ever blocks a subscription):

* the **executor thread** spins the node: every input subscription decodes its message
  (`joshua.ros.io`), rejects malformed ones with a reason, and stores the result in a
  `LatestCache` (latest value per topic, with its stamp); it also runs the 1 Hz diagnostics timer.
* the **cycle thread** (`joshua-inference`) runs the model. In TIMER mode it is a timing loop at
  `control_rate_hz` (ticks lost to an overrun are counted, not caught up). In ON_MESSAGE mode it
  spins its own executor with an internal node, `<name>_cycle`, that owns only the trigger
  subscription, and the cycle runs inline in that callback: no thread hand-off between the trigger
  and the model, while the other inputs keep flowing on the main node (triggers that arrive while
  a cycle runs wait in the depth-1 queue: the next cycle uses the newest inputs). Each cycle
  snapshots the cache, checks that every required input is fresh (`max_input_age_ms`), builds an
  `Observation`, calls `model.forward` and validates its output in one guarded region
  (`joshua.ros.cycle.run_cycle`), checks freshness again, and publishes what the motion guard
  (`joshua.ros.guard`: position clip, per-joint step limit) makes of it.

Chunked models (`{"action_chunk": (T, D)}`):

* `trajectory_msgs/JointTrajectory` output: the whole chunk is one message, point i at
  time_from_start (i+1)/control_rate_hz; the controller interpolates, nothing is queued.
* `Float64MultiArray` / `JointState` output: chunk row 0 is published at once and the rest is
  queued and drained one action per 1/control_rate_hz. A **new chunk replaces the queue**: what is
  left of the old chunk is discarded (counted as `chunk_actions_discarded`), because it was
  planned from older observations. In TIMER mode the model only runs when the queue is empty, so
  nothing is discarded there; in ON_MESSAGE mode each trigger computes a fresh chunk. Inputs are
  checked before every drained action too: when a required input goes stale the queue is dropped
  and nothing moves.

Safety (docs/safety.md has every rule): with `enable_control: false` (the default in
conf/model/*.yaml) no command publisher is even created; actions are computed, guarded and logged
(throttled). Stale inputs skip the cycle with a reason (counted, throttled warning, `/diagnostics`)
and re-anchor the step limit on the measured position. A model exception or malformed output is
counted and the node keeps cycling; a model call past `model_deadline_ms` turns `/diagnostics`
ERROR (a watchdog timer on the diagnostics group) and its result is dropped; `control_rate_hz` caps
cycles and drains in both trigger modes. A crashed cycle thread stops all commands and is recorded
in `stats.fatal` (infer.py exits 3). SIGINT/SIGTERM stop `run_node` within a second and print the
summary.
"""

from __future__ import annotations

import collections
import contextlib
import gc
import itertools
import logging
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from joshua.config.validate import DEFAULT_MAX_INPUT_AGE_MS, DEFAULT_MODEL_DEADLINE_MS
from joshua.models.base import ModelBase
from joshua.models.observation import Observation
from joshua.models.registry import build_model, model_type_name
from joshua.proto import joshua_pb2
from joshua.ros import io as rosio
from joshua.ros import qos as rosqos
from joshua.ros import transport
from joshua.ros.cycle import CycleStats, run_cycle
from joshua.ros.executors import make_executor, spin_until
from joshua.ros.guard import MotionLimiter, RateCap
from joshua.ros.sim_process import SimProcess
from joshua.ros.sync import LatestCache, check_fresh, stale_ages_ms

log = logging.getLogger("joshua.ros.inference")

ModelConfig = joshua_pb2.ModelConfig
FLOAT_ARRAY = "std_msgs/Float64MultiArray"
TRAJECTORY = "trajectory_msgs/JointTrajectory"
JOINT_STATE = "sensor_msgs/JointState"
DIAGNOSTICS_TOPIC = "/diagnostics"
DEFAULT_NODE_NAME = "joshua_inference"
LATENCY_WINDOW = 100_000  # cycles kept for the summary's percentiles
DIAGNOSTICS_WINDOW = 1_000  # cycles the 1 Hz diagnostics percentiles cover
WATCHDOG_PERIOD_S = 0.05  # how often the hung-model watchdog looks at the call in flight
# The first model call also pays for lazy initialisation (weights to the device, CUDA graph capture,
# kernel autotuning), so its deadline is this many times model_deadline_ms.
FIRST_CALL_DEADLINE_FACTOR = 10.0

try:  # the node class needs rclpy; the module stays importable (docs, type checks) without it
    from rclpy.node import Node as _Node
except ImportError:  # pragma: no cover - exercised only where the ros extra is missing
    _Node = object  # type: ignore[assignment,misc]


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


@dataclass
class InputSpec:
    """One configured input topic, resolved: what it decodes to and where it goes in the Observation."""

    topic: str
    msg_type: str
    kind: str  # image | compressed | joints | text | vector
    required: bool
    name: str  # camera name for images; the Observation.extras key for vectors; topic otherwise
    config: joshua_pb2.TopicConfig


_KINDS = {
    "sensor_msgs/Image": "image",
    "sensor_msgs/CompressedImage": "compressed",
    "sensor_msgs/JointState": "joints",
    "std_msgs/String": "text",
    "geometry_msgs/PointStamped": "vector",
    "std_msgs/Float64MultiArray": "vector",
}


def resolve_inputs(config: joshua_pb2.SystemConfig) -> list[InputSpec]:
    cameras_by_topic = {cam.topic: cam.name for cam in config.robot.cameras}
    specs = []
    for topic in config.ai.model.input_topics:
        kind = _KINDS.get(topic.msg_type)
        if kind is None:
            raise ValueError(
                f"input {topic.name}: unsupported msg_type {topic.msg_type!r}; allowed: {', '.join(_KINDS)}"
            )
        if kind in ("image", "compressed"):
            name = topic.camera or cameras_by_topic.get(topic.name) or topic.name.strip("/").replace("/", "_")
        elif kind == "vector":
            name = topic.key or topic.name
        else:
            name = topic.name
        specs.append(InputSpec(topic.name, topic.msg_type, kind, topic.required, name, topic))
    return specs


def _ms(model: joshua_pb2.ModelConfig, field: str, default_ms: float) -> float:
    """A ModelConfig millisecond setting in seconds; `default_ms` when unset (0 stays 0: off)."""
    return (getattr(model, field) if model.HasField(field) else default_ms) / 1000.0


def _resize(image: np.ndarray, width: int, height: int) -> np.ndarray:
    """ai.model.image_mismatch RESIZE: bilinear resize of an 8-bit image to the camera's size."""
    from PIL import Image as PILImage

    if image.dtype != np.uint8:
        raise rosio.MessageError(f"cannot resize a {image.dtype} image (RESIZE handles 8-bit images)")
    resized = PILImage.fromarray(image).resize((width, height), PILImage.BILINEAR)
    return np.asarray(resized)


def joint_names_of(config: joshua_pb2.SystemConfig) -> list[str]:
    names = [j.name for j in config.robot.joints]
    return names or [f"joint_{i}" for i in range(config.ai.model.action_dim)]


class InferenceNode(_Node):
    """rclpy node: subscriptions → LatestCache → cycle thread → model → guarded command publisher.

    `model` may be passed in (tests, benches); otherwise it is built from `config.ai.model` with
    `joshua.models.build_model` and closed with the node. `publish_trace` adds a `~/trace`
    std_msgs/Header per published cycle (stamp = the trigger message's stamp, frame_id = cycle
    number), which `bench/ros_latency.py` pairs with the actions to measure end-to-end latency.
    """

    def __init__(
        self,
        config: joshua_pb2.SystemConfig,
        *,
        model: ModelBase | None = None,
        context: Any = None,
        node_name: str = DEFAULT_NODE_NAME,
        publish_trace: bool = False,
        max_cycles: int = 0,
        log_period_s: float = 2.0,
    ):
        from rclpy.callback_groups import MutuallyExclusiveCallbackGroup

        super().__init__(node_name, context=context)
        self._ros_clock = self.get_clock()
        self.config = config
        self.model_config = mc = config.ai.model
        self.stats = CycleStats()
        # Bounded: a node may run for days; percentiles are over the most recent cycles.
        self.stats.latencies = collections.deque(maxlen=LATENCY_WINDOW)  # type: ignore[assignment]
        self.stats.input_latencies = collections.deque(maxlen=LATENCY_WINDOW)  # type: ignore[assignment]
        self.joint_names = joint_names_of(config)
        self.action_dim = mc.action_dim or len(self.joint_names)
        self.limiter = MotionLimiter.from_config(config)
        self._owns_model = model is None
        self.model = model if model is not None else build_model(mc)
        if len(config.robot.joints):
            self.model.set_joint_limits(self.limiter.lower, self.limiter.upper)
        self.specs = resolve_inputs(config)
        self.required = [s.topic for s in self.specs if s.required]
        self.joint_topic = next((s.topic for s in self.specs if s.kind == "joints"), None)
        # finalize() fills these; the fallbacks keep a hand-built config on the safe defaults too
        self.max_age_s = _ms(mc, "max_input_age_ms", DEFAULT_MAX_INPUT_AGE_MS)
        self.chunk_age_s = _ms(mc, "max_chunk_age_ms", self.max_age_s * 1e3)
        self.deadline_s = _ms(mc, "model_deadline_ms", DEFAULT_MODEL_DEADLINE_MS)
        self.period_s = 1.0 / (mc.control_rate_hz or 30.0)
        self.rate_cap = RateCap(1.0 / self.period_s)
        self.on_message = mc.trigger == ModelConfig.ON_MESSAGE
        self.trigger_topic = mc.trigger_topic
        self.output_type = mc.output_msg_type or FLOAT_ARRAY
        self.enable_control = bool(mc.enable_control)
        self.max_cycles = int(max_cycles)
        self.default_task = config.ai.data_store.metadata.get("task", "")
        self.cache = LatestCache(clock=self.now)
        self._throttle = Throttle(log_period_s)
        self._queue: collections.deque[np.ndarray] = collections.deque()
        self._chunk_time = 0.0  # node-clock time of the observation the queued chunk came from
        self._call_started: float | None = None  # monotonic start of the model call in flight
        self._call_hung = False  # the call in flight passed the deadline (counted once)
        self._calls_returned = 0  # model calls that came back (the first one gets a longer deadline)
        self._queue_lock = threading.Lock()
        self._stop = threading.Event()
        self.done = threading.Event()  # set when max_cycles is reached or the node stops
        self._worker: threading.Thread | None = None
        self._last_trigger_count = 0
        self._last_problem = ""
        self._state = "starting"
        self._joint_orders: dict[str, rosio.JointOrder] = {}

        self._inputs_group = MutuallyExclusiveCallbackGroup()
        self._diag_group = MutuallyExclusiveCallbackGroup()
        # ON_MESSAGE: the trigger topic is subscribed by a second, internal node spun by the cycle
        # thread's own executor, and its callback runs the cycle inline (no thread hand-off, so the
        # latency is the echo's plus the model's); the other inputs stay on this node.
        self._cycle_node = None
        self._cycle_executor = None
        self._drain_timer = None
        if self.on_message:
            import rclpy

            self._cycle_node = rclpy.create_node(f"{node_name}_cycle", context=context)
        for spec in self.specs:
            msg_cls = rosio.message_class(spec.msg_type)
            profile = rosqos.input_qos(spec.config)
            callback = self._make_callback(spec)
            if self._cycle_node is not None and spec.topic == self.trigger_topic:
                self._cycle_node.create_subscription(
                    msg_cls, spec.topic, self._make_trigger(callback), profile
                )
            else:
                self.create_subscription(
                    msg_cls, spec.topic, callback, profile, callback_group=self._inputs_group
                )
            log.debug("subscribed %s (%s, %s)", spec.topic, spec.msg_type, rosqos.describe(profile))

        self._publisher = None
        if self.enable_control:
            self._publisher = self.create_publisher(
                rosio.message_class(self.output_type), mc.output_topic, rosqos.command_qos(mc.output_qos)
            )
        self._trace_pub = None
        if publish_trace:
            from rclpy.qos import QoSProfile
            from std_msgs.msg import Header

            self._header = Header
            self._trace_pub = self.create_publisher(Header, "~/trace", QoSProfile(depth=100))
        from diagnostic_msgs.msg import DiagnosticArray

        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._diag_timer = self.create_timer(1.0, self.publish_diagnostics, callback_group=self._diag_group)
        self._watchdog_timer = None
        if self.deadline_s:
            self._watchdog_timer = self.create_timer(
                WATCHDOG_PERIOD_S, self._watchdog, callback_group=self._diag_group
            )
        self._warn_opt_outs()

    def _warn_opt_outs(self) -> None:
        """Say at start which of the guard's checks this config turned off, and what that means."""
        mc = self.model_config
        if not self.max_age_s:
            log.warning(
                "ai.model.max_input_age_ms = 0: input freshness is NOT checked; the node acts on inputs "
                "of any age (a stalled camera or driver keeps the robot moving). Default: %.0f ms",
                DEFAULT_MAX_INPUT_AGE_MS,
            )
        if not self.chunk_age_s:
            log.warning("ai.model.max_chunk_age_ms = 0: queued chunk actions are sent however old their observation")
        if not self.deadline_s:
            log.warning("ai.model.model_deadline_ms = 0: a hung model is not reported")
        if self.enable_control:
            free = [j.name for j in self.config.robot.joints if j.max_velocity <= 0]
            if free:
                log.warning(
                    "robot.joints %s have no max_velocity: their commands are not step-limited "
                    "(set max_velocity, rad/s or m/s, to bound every step to max_velocity / control_rate_hz)",
                    free,
                )
        log.info(
            "guard: max_input_age_ms %g, max_chunk_age_ms %g, model_deadline_ms %g, rate cap %g Hz",
            self.max_age_s * 1e3, self.chunk_age_s * 1e3, self.deadline_s * 1e3, mc.control_rate_hz or 30.0,
        )

    # -- time ----------------------------------------------------------------------------------

    def now(self) -> float:
        """The node clock in seconds (ROS time: the wall clock, or /clock with use_sim_time)."""
        clock = self._ros_clock
        if clock.ros_time_is_active:
            return clock.now().nanoseconds * 1e-9
        return time.time()  # what ROS time is without sim time, at a quarter of the cost

    # -- inputs (executor thread) --------------------------------------------------------------

    def _make_callback(self, spec: InputSpec):
        cache, kind, topic = self.cache, spec.kind, spec.topic
        if kind == "joints":
            order = self._joint_orders.setdefault(topic, rosio.JointOrder(self.joint_names))

            def decode(msg):
                arrays = rosio.joint_state_to_arrays(msg, order)
                for field, values in (("velocities", arrays.velocities), ("efforts", arrays.efforts)):
                    if not np.all(np.isfinite(values)):  # the model would see them as it sees positions
                        raise rosio.MessageError(f"JointState {field} contain NaN/inf")
                return arrays
        elif kind in ("image", "compressed"):
            decode = self._image_decoder(spec)
        elif kind == "vector" and spec.msg_type == "geometry_msgs/PointStamped":
            decode = rosio.point_msg_to_array
        elif kind == "vector":
            decode = rosio.float64_multiarray_to_array
        else:
            decode = rosio.string_msg_to_text

        def callback(msg) -> None:
            received = self.now()
            try:
                value = decode(msg)
            except rosio.MessageError as err:
                self._reject(topic, err.reason)
                return
            except Exception as err:  # never let a bad message kill the executor
                self._reject(topic, f"{type(err).__name__}: {err}")
                return
            cache.put(topic, value, rosio.header_stamp(msg), received)

        return callback

    def _image_decoder(self, spec: InputSpec):
        """Decode, then hold the image to its robot.cameras[] entry: size and (raw images) encoding."""
        raw = spec.kind == "image"
        base = rosio.image_msg_to_array if raw else rosio.compressed_image_msg_to_array
        index, camera = next(
            ((i, c) for i, c in enumerate(self.config.robot.cameras) if c.name == spec.name), (None, None)
        )
        if camera is None:
            return base
        path = f"robot.cameras[{index}] ({camera.name})"
        resize = self.model_config.image_mismatch == ModelConfig.RESIZE
        want = (camera.height, camera.width)

        def decode(msg):
            if raw and camera.encoding and msg.encoding.lower() != camera.encoding.lower():
                raise rosio.MessageError(
                    f"Image encoding {msg.encoding!r}, but {path} is {camera.encoding!r}"
                )
            image = base(msg)
            if camera.width and camera.height and image.shape[:2] != want:
                if not resize:
                    raise rosio.MessageError(
                        f"Image {image.shape[1]}x{image.shape[0]}, but {path} is {camera.width}x{camera.height} "
                        "(ai.model.image_mismatch: RESIZE resizes instead)"
                    )
                image = _resize(image, camera.width, camera.height)
            return image

        return decode

    def _reject(self, topic: str, reason: str) -> None:
        self.cache.reject(topic)
        self.stats.rejected_messages += 1
        held = self._throttle(f"reject:{topic}")
        if held is not None:
            more = f" (+{held} more)" if held else ""
            log.warning("dropped a malformed message on %s: %s%s", topic, reason, more)

    def _make_trigger(self, store):
        trigger_topic = self.trigger_topic

        def on_trigger(msg) -> None:
            store(msg)  # decode + cache (or reject)
            if self._stop.is_set() or self.done.is_set():
                return
            entry = self.cache.get(trigger_topic)
            if entry is None or entry.count == self._last_trigger_count:
                return  # the message was rejected: nothing new to act on
            self._last_trigger_count = entry.count
            if self._reached_max():
                return
            if not self._admit():
                return  # a trigger flood: control_rate_hz caps the cycles, the newest inputs wait
            if self._cycle(trigger_stamp=entry.stamp):
                self._arm_drain()

        return on_trigger

    def _arm_drain(self) -> None:
        """ON_MESSAGE with a queued chunk: drain it at the control rate on the cycle executor."""
        if self._cycle_node is None or not self.queue_length():
            return
        if self._drain_timer is None:
            self._drain_timer = self._cycle_node.create_timer(self.period_s, self._on_drain_timer)
        else:
            self._drain_timer.reset()

    def _on_drain_timer(self) -> None:
        if self._stop.is_set() or not self.queue_length():
            self._drain_timer.cancel()
            return
        if self._admit():
            self._drain()

    def _admit(self) -> bool:
        """The publish-rate cap: False (counted) when this cycle / drain would exceed control_rate_hz."""
        if self.rate_cap.admit(time.monotonic()):
            return True
        self.stats.rate_capped += 1
        return False

    # -- the cycle thread ----------------------------------------------------------------------

    def start(self) -> None:
        """Start the cycle thread (the executor must be spinning the node already or soon)."""
        if self._worker is not None:
            return
        self._state = "running"
        if self._cycle_node is not None:
            self._cycle_executor = make_executor(self.context)
            self._cycle_executor.add_node(self._cycle_node)
            target = self._spin_cycle
        else:
            target = self._run
        self._worker = threading.Thread(target=target, name="joshua-inference", daemon=True)
        self._worker.start()

    def stop(self, timeout_s: float = 1.0) -> None:
        """Stop the cycle thread; waits up to timeout_s for a model call in flight."""
        self._stop.set()
        if self._cycle_executor is not None:
            self._cycle_executor.wake()
        if self._worker is not None and self._worker is not threading.current_thread():
            self._worker.join(timeout_s)
            if self._worker.is_alive():
                log.warning("inference thread still busy in the model after %.1f s; leaving it", timeout_s)
            elif self._cycle_executor is not None:
                self._cycle_executor.shutdown(timeout_sec=0.5)
                self._cycle_executor = None
        started = self._call_started
        if started is not None and self.deadline_s and not self._call_hung and (
            time.monotonic() - started > self._call_deadline()
        ):
            self.stats.model_timeouts += 1  # still hung at the end of the run
        if self._state != "error":
            self._state = "stopped"
        self.done.set()

    def destroy_node(self) -> None:
        self.stop()
        if self._cycle_node is not None:
            self._cycle_node.destroy_node()
            self._cycle_node = None
        if self._owns_model:
            try:
                self.model.close()
            except Exception:
                log.exception("model.close failed")
        super().destroy_node()

    def _run(self) -> None:
        try:
            self._run_timer()
        except BaseException as err:  # a bug here must be loud (ERROR diagnostic, exit code), never hang
            self._crashed(err)
        finally:
            self.done.set()

    def _spin_cycle(self) -> None:
        try:
            while not self._stop.is_set() and not self.done.is_set():
                self._cycle_executor.spin_once(timeout_sec=0.1)
        except BaseException as err:
            if not self._stop.is_set():
                self._crashed(err)
        finally:
            self.done.set()

    def _crashed(self, err: BaseException) -> None:
        """The cycle thread died: no more commands. Recorded in stats.fatal, so the run exits non-zero."""
        with self._queue_lock:
            self._queue.clear()
        self.stats.fatal = f"inference thread crashed: {type(err).__name__}: {err}"
        log.error("%s; no more commands are sent", self.stats.fatal, exc_info=err)
        self._state = "error"
        self._last_problem = self.stats.fatal
        self.publish_diagnostics()

    def _reached_max(self) -> bool:
        if self.max_cycles and self.stats.cycles >= self.max_cycles:
            self.done.set()
            return True
        return False

    def _run_timer(self) -> None:
        period = self.period_s
        next_tick = time.monotonic()
        while not self._stop.is_set():
            delay = next_tick - time.monotonic()
            if delay > 0 and self._stop.wait(delay):
                break
            behind = time.monotonic() - next_tick
            if behind > period:  # the previous cycle overran: those ticks are lost, not caught up
                missed = int(behind // period)
                self.stats.missed_ticks += missed
                next_tick += missed * period
            next_tick += period
            with self._queue_lock:
                queued = bool(self._queue)
            if queued:
                if self._admit():
                    self._drain()
            else:
                if self._reached_max():
                    break
                if self._admit():
                    self._cycle()

    def _check_inputs(self) -> tuple[dict, str]:
        now = self.now()
        entries = self.cache.snapshot()
        ok, reason = check_fresh(entries, self.required, self.max_age_s, now)
        if not ok:
            self.stats.skip(reason)
            self.stats.stale_inputs += 1
            self._problem(reason, level="warning", detail=stale_ages_ms(entries, self.required, now))
            self._halt()
            return entries, reason
        return entries, ""

    def _halt(self) -> None:
        """Stop commanding: drop the queue and re-anchor the next command on the measured position
        (while nothing was commanded the robot may have been moved, or may still be moving)."""
        self.limiter.reset()
        with self._queue_lock:
            if self._queue:
                self.stats.chunk_actions_discarded += len(self._queue)
                self._queue.clear()

    def _observation_time(self, entries: dict) -> float:
        """When the cycle's observation was taken: the oldest stamp / receipt of its required inputs."""
        times = [min(entries[t].stamp, entries[t].received) for t in self.required if t in entries]
        return min(times) if times else self.now()

    def _measured(self) -> np.ndarray | None:
        """The robot's latest measured joint positions (the step limit's reference at start)."""
        entry = self.cache.get(self.joint_topic) if self.joint_topic else None
        return None if entry is None else entry.value.positions

    def _observation(self, entries: dict) -> Observation:
        obs = Observation(joint_names=list(self.joint_names), task=self.default_task)
        have_joints = False
        for spec in self.specs:
            entry = entries.get(spec.topic)
            if entry is None:
                continue
            obs.stamps[spec.topic] = entry.stamp
            if spec.kind in ("image", "compressed"):
                obs.images[spec.name] = entry.value
            elif spec.kind == "joints":
                if not have_joints:
                    obs.joint_positions, obs.joint_velocities, obs.joint_efforts = entry.value
                    have_joints = True
                else:
                    obs.extras[spec.topic] = entry.value.positions
            elif spec.kind == "vector":
                obs.extras[spec.name] = entry.value
            elif spec.kind == "text" and entry.value:
                obs.task = entry.value
        return obs

    def _cycle(self, trigger_stamp: float | None = None) -> bool:
        """One model cycle. True when something was published (or would be, enable_control off)."""
        entries, reason = self._check_inputs()
        if reason:
            return False
        observed_at = self._observation_time(entries)
        observation = self._observation(entries)
        self._call_hung = False
        self._call_started = time.monotonic()
        try:
            output = run_cycle(self.model, self.action_dim, observation, self.stats, on_error=self._model_error)
        finally:
            deadline = self._call_deadline()
            started, self._call_started = self._call_started, None
            self._calls_returned += 1
        if output is None:
            if self.stats.skip_reasons:
                last = next(reversed(self.stats.skip_reasons))
                self._problem(last, level="warning")
            return False
        if deadline and time.monotonic() - started > deadline:
            if not self._call_hung:
                self.stats.model_timeouts += 1
            reason = f"model past its deadline ({deadline * 1e3:.0f} ms, model_deadline_ms): result discarded"
            self.stats.skip(reason)
            self._halt()
            self._problem(reason, level="error")
            return False
        age = self.now() - observed_at
        if self.max_age_s and age > self.max_age_s:  # the model took long enough for the world to move
            self.stats.stale_after_inference += 1
            reason = f"stale after inference (observation older than {self.max_age_s * 1e3:.0f} ms when the model returned)"
            self.stats.skip(reason)
            self._halt()
            self._problem(reason, level="warning")
            return False
        if self.output_type == TRAJECTORY:
            points = output.chunk if output.chunk is not None else output.actions[None]
            sent = self._publish_trajectory(points, observed_at)
        elif output.chunk is not None:
            with self._queue_lock:
                self.stats.chunk_actions_discarded += len(self._queue)
                self._queue = collections.deque(output.chunk[1:])
                self._chunk_time = observed_at
            sent = self._publish_action(output.chunk[0])
        else:
            sent = self._publish_action(output.actions)
        if not sent:
            return False
        if trigger_stamp is not None:
            self.stats.input_latencies.append(max(0.0, self.now() - trigger_stamp))
        if self._trace_pub is not None:
            self._trace_pub.publish(
                self._header(stamp=rosio.to_stamp(trigger_stamp or 0.0), frame_id=str(self.stats.cycles))
            )
        if self._state != "running":
            log.info("inputs fresh again: cycling")
        self._state = "running"
        self._last_problem = ""
        return True

    def _drain(self) -> None:
        _, reason = self._check_inputs()
        if reason:
            return
        with self._queue_lock:
            if not self._queue:
                return
            if self.chunk_age_s and self.now() - self._chunk_time > self.chunk_age_s:
                expired = len(self._queue)
                self._queue.clear()
            else:
                expired = 0
                action = self._queue.popleft()
        if expired:  # planned from an observation too old to act on now: the next tick runs the model
            self.stats.chunk_actions_expired += expired
            self.stats.skip(f"chunk expired (observation older than max_chunk_age_ms {self.chunk_age_s * 1e3:.0f})")
            return
        self._publish_action(action)

    def _call_deadline(self) -> float:
        """Seconds the model call in flight may take (0: no deadline)."""
        return self.deadline_s * (FIRST_CALL_DEADLINE_FACTOR if self._calls_returned == 0 else 1.0)

    def _watchdog(self) -> None:
        """Diagnostics thread: a model call past its deadline is reported at once, as ERROR."""
        started, deadline = self._call_started, self._call_deadline()
        if started is None or self._call_hung or time.monotonic() - started <= deadline:
            return
        self._call_hung = True
        self.stats.model_timeouts += 1
        self._problem(
            f"model hung: no result within {deadline * 1e3:.0f} ms (model_deadline_ms); no commands",
            level="error",
        )

    def _model_error(self, err: BaseException) -> None:
        self._problem(f"model error: {type(err).__name__}", level="error", exc=err)

    def _problem(
        self, reason: str, level: str = "warning", detail: Any = None, exc: BaseException | None = None
    ) -> None:
        changed = reason != self._last_problem
        self._last_problem = reason
        self._state = "error" if level == "error" else "skipping"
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
                    self.stats.cycles,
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
            self.publish_diagnostics()

    # -- outputs -------------------------------------------------------------------------------

    def _publish_action(self, action: np.ndarray) -> bool:
        command = self.limiter.command(action, time.monotonic(), self._measured())
        if not self._guarded(command):
            return False
        positions = command.positions
        if self.output_type == JOINT_STATE:
            msg = rosio.arrays_to_joint_state(self.joint_names, positions, stamp=self.now())
        elif self.output_type == TRAJECTORY:
            msg = rosio.chunk_to_joint_trajectory(positions[None], self.joint_names, self.period_s)
        else:
            msg = rosio.array_to_float64_multiarray(positions)
        self._send(msg, positions)
        return True

    def _publish_trajectory(self, points: np.ndarray, observed_at: float) -> bool:
        times = self.period_s * np.arange(1, len(points) + 1)  # what chunk_to_joint_trajectory stamps
        if self.chunk_age_s and len(points) > 1:
            # The controller plays the points after the node has stopped sending (stale inputs): only
            # those reached while the observation is younger than max_chunk_age_ms go out (at least one).
            age = self.now() - observed_at
            keep = max(1, int(np.count_nonzero(age + times <= self.chunk_age_s)))
            if keep < len(points):
                self.stats.chunk_actions_expired += len(points) - keep
                points, times = points[:keep], times[:keep]
        command = self.limiter.trajectory(points, times, time.monotonic(), self._measured())
        if not self._guarded(command):
            return False
        msg = rosio.chunk_to_joint_trajectory(command.positions, self.joint_names, self.period_s)
        self._send(msg, command.positions[0])
        return True

    def _guarded(self, command) -> bool:
        """Count what the motion guard did to a command; False when it refused to send any."""
        if command is None:
            self.stats.no_reference += 1
            reason = f"no measured joint position on {self.joint_topic} to limit the first step from"
            self.stats.skip(reason)
            self._problem(reason, level="warning")
            return False
        self.stats.step_limited += command.limited
        self.stats.position_clipped += command.clipped
        self.stats.max_step = max(self.stats.max_step, command.max_step)
        return True

    def _send(self, msg: Any, first_action: np.ndarray) -> None:
        if self._publisher is None:
            if self._throttle("would-publish") is not None:
                log.info(
                    "would publish %s on %s (enable_control=false): %s",
                    self.output_type,
                    self.model_config.output_topic,
                    np.array2string(np.asarray(first_action), precision=3),
                )
            return
        self._publisher.publish(msg)
        self.stats.actions_published += 1

    def publish_diagnostics(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        level = {
            "running": DiagnosticStatus.OK,
            "starting": DiagnosticStatus.OK,
            "stopped": DiagnosticStatus.OK,
        }.get(self._state, DiagnosticStatus.ERROR if self._state == "error" else DiagnosticStatus.WARN)
        started = self._call_started
        if started is not None and self.deadline_s and time.monotonic() - started > self._call_deadline():
            level = DiagnosticStatus.ERROR  # hung right now, whatever the last cycle said
        stats = self.stats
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
            "queued_actions": self.queue_length(),
            "max_input_age_ms": round(self.max_age_s * 1e3, 3) if self.max_age_s else "off",
            "model_deadline_ms": round(self.deadline_s * 1e3, 3) if self.deadline_s else "off",
        }
        recent = np.fromiter(itertools.islice(reversed(stats.latencies), DIAGNOSTICS_WINDOW), dtype=float)
        if recent.size:
            counters["latency_p50_ms"] = round(float(np.percentile(recent, 50)) * 1e3, 4)
            counters["latency_p99_ms"] = round(float(np.percentile(recent, 99)) * 1e3, 4)
        values = [KeyValue(key=k, value=str(v)) for k, v in counters.items()]
        values += [KeyValue(key=f"skipped: {r}", value=str(c)) for r, c in self.stats.skip_reasons.items()]
        values.append(KeyValue(key="enable_control", value=str(self.enable_control).lower()))
        status = DiagnosticStatus(
            level=level,
            name=f"{self.get_name()}: {model_type_name(self.model_config.type)}",
            message=self._last_problem or self._state,
            hardware_id=self.config.robot.name,
            values=values,
        )
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        with contextlib.suppress(Exception):  # the context may be shutting down
            self._diag_pub.publish(msg)

    def queue_length(self) -> int:
        with self._queue_lock:
            return len(self._queue)


# ---------------------------------------------------------------------------------------------
# run_node: what `infer.py` runs when run.dry_run is false
# ---------------------------------------------------------------------------------------------


def _install_signal_handlers(stop: threading.Event, received: dict) -> dict:
    if threading.current_thread() is not threading.main_thread():
        return {}
    previous = {}

    def handler(signum, _frame):
        received.setdefault("at", time.monotonic())
        received.setdefault("name", signal.Signals(signum).name)
        log.info("%s: shutting down", signal.Signals(signum).name)
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.getsignal(sig)
        signal.signal(sig, handler)
    return previous


def _wait_for_inputs(
    node: InferenceNode, stop: threading.Event, timeout_s: float, sim: SimProcess | None
) -> bool:
    deadline = time.monotonic() + timeout_s

    def ready(topic: str) -> bool:
        if node.on_message and topic == node.trigger_topic:  # its subscription spins only once started
            return node.count_publishers(topic) > 0
        return node.cache.get(topic) is not None

    start = time.monotonic()
    while not stop.is_set() and time.monotonic() < deadline:
        if all(ready(t) for t in node.required):
            log.info("inputs ready after %.1f s", time.monotonic() - start)
            return True
        if sim is not None and not sim.alive():
            return False
        stop.wait(0.05)
    return False


def run_node(
    config: joshua_pb2.SystemConfig,
    *,
    model: ModelBase | None = None,
    ready_timeout_s: float = 60.0,
    publish_trace: bool = False,
) -> CycleStats:
    """Run the inference node until run.duration_s / run.max_cycles / SIGINT / SIGTERM.

    With run.with_sim the simulated robot starts first (a subprocess running joshua.ros.sim_robot)
    and the node waits for its required inputs before the clock starts, so the summary counts the
    run, not the start-up. Returns the run's CycleStats (the caller prints the summary).
    """
    import rclpy

    stop = threading.Event()
    received: dict = {}
    previous = _install_signal_handlers(stop, received)
    transport.configure()  # before the first participant (and inherited by the sim subprocess)
    context = rclpy.Context()
    rclpy.init(context=context)
    sim = node = executor = spinner = None
    spinning = threading.Event()  # set: the input executor's thread stops
    stats = CycleStats()
    try:
        if config.run.with_sim:
            sim = SimProcess(config)
        node = InferenceNode(
            config,
            model=model,
            context=context,
            publish_trace=publish_trace,
            max_cycles=config.run.max_cycles,
        )
        stats = node.stats
        episodes = _watch_episodes(node, config)
        # Everything built so far (imports, model, node) lives as long as the process: move it out
        # of the cyclic collector's reach, so a full collection during a cycle walks only what the
        # cycles allocate (~0.01 ms) instead of ~30k objects (~5–15 ms, a p99 spike at 200 Hz).
        gc.collect()
        gc.freeze()
        executor = make_executor(context)
        executor.add_node(node)
        spinner = threading.Thread(target=spin_until, args=(executor, spinning), name="joshua-ros", daemon=True)
        spinner.start()
        mc = config.ai.model
        log.info(
            "inference node up: model %s, %s trigger at %.0f Hz, inputs %s → %s %s (%s)",
            model_type_name(mc.type),
            "on_message(" + mc.trigger_topic + ")" if node.on_message else "timer",
            mc.control_rate_hz,
            [s.topic for s in node.specs],
            mc.output_msg_type,
            mc.output_topic,
            "publishing" if node.enable_control else "enable_control=false: computing and logging only",
        )
        if sim is not None and node.required:
            log.info("waiting for the simulated robot's %s", ", ".join(node.required))
            if not _wait_for_inputs(node, stop, ready_timeout_s, sim) and not stop.is_set():
                log.error("no input from the simulated robot (see %s)", sim.log_path)
                stop.set()
        if not stop.is_set():
            node.start()
            deadline = time.monotonic() + config.run.duration_s if config.run.duration_s else float("inf")
            while not stop.is_set() and not node.done.is_set() and time.monotonic() < deadline:
                if sim is not None and not sim.alive():
                    log.error(
                        "the simulated robot exited (code %s; see %s)", sim.proc.returncode, sim.log_path
                    )
                    break
                stop.wait(min(0.05, max(0.0, deadline - time.monotonic())))
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if node is not None:
            node.stop()
            if stats.fatal:
                log.error("the run ended early: %s", stats.fatal)
        spinning.set()
        if executor is not None:
            executor.wake()
        if spinner is not None:
            spinner.join(1.0)
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        context.try_shutdown()
        if sim is not None:
            sim.stop()
            _report_sim(sim)
            stats.task.update(task_metrics(sim.metrics_path, episodes))
            if "goal_distance_end_m" in stats.task:
                log.info("goal distance over time (s, m): %s", sim.metrics_path)
        elif episodes:
            stats.task.update(task_metrics(None, episodes))
        if received:
            log.info("stopped %.2f s after %s", time.monotonic() - received["at"], received["name"])
    return stats


def _watch_episodes(node: InferenceNode, config: joshua_pb2.SystemConfig) -> dict[int, dict]:
    """The sim's episode verdicts (robot.sim.episode_topic, JSON per state change), by episode."""
    topic = config.robot.sim.episode_topic if config.robot.HasField("sim") else ""
    seen: dict[int, dict] = {}
    if not topic:
        return seen
    import json

    from std_msgs.msg import String

    def on_episode(msg: String) -> None:
        try:
            status = json.loads(msg.data)
            seen[int(status["episode"])] = status
        except (ValueError, KeyError, TypeError):
            log.debug("unreadable episode status on %s: %r", topic, msg.data[:200])

    node.create_subscription(String, topic, on_episode, rosqos.command_qos())
    return seen


def task_metrics(sim_metrics: Path | None, episodes: dict[int, dict]) -> dict[str, float | int]:
    """The summary's task lines: goal distance (m) at the first command, at the end, its minimum
    (from the sim's samples, `sim_task.json`), and the episodes the sim judged, with successes."""
    import json

    out: dict[str, float | int] = {}
    try:
        data = json.loads(sim_metrics.read_text()) if sim_metrics is not None else {}
    except (OSError, ValueError):
        data = {}
    samples = data.get("goal_distance") or []
    first = data.get("first_command_s")
    if samples:
        acting = [d for t, d in samples if first is None or t >= first] or [samples[-1][1]]
        out["goal_distance_start_m"] = round(acting[0], 4)
        out["goal_distance_end_m"] = round(acting[-1], 4)
        out["goal_distance_min_m"] = round(min(acting), 4)
    ended = [s for s in episodes.values() if s.get("state") not in (None, "running")]
    if episodes:
        out["episodes_ended"] = len(ended)
        out["episodes_success"] = sum(1 for s in ended if s.get("success") or s.get("state") == "success")
    return out


def _report_sim(sim: SimProcess) -> None:
    """Repeat the sim robot's closing lines (commands taken, frames, video) in this log."""
    try:
        lines = sim.log_path.read_text().splitlines()
    except OSError:
        return
    for line in lines:
        if "sim robot stopping" in line or "camera video" in line or "Traceback" in line or "Error" in line:
            log.info("%s", line.split(": ", 1)[-1] if line.startswith("joshua.") else line)
