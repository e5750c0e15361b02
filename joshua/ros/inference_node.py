"""The generic ROS 2 inference node: any registered model, configured only by SystemConfig.

    python infer.py model=random_noise robot=sim_arm            # Hydra
    python infer.py --config conf/presets/sim_random_noise.pbtxt

`InferenceNode` composes four parts, each with one job, and runs one cycle through them:

* **inputs** (`joshua.ros.inputs.NodeInputs`, executor thread): every input subscription decodes
  its message (`joshua.ros.io`), rejects malformed ones with a reason, and stores the result in a
  `LatestCache` (latest value per topic, with its stamp); a cycle takes one snapshot, checks that
  every required input is fresh (`max_input_age_ms`) and builds the `Observation`.
* **scheduling** (`joshua.ros.schedule`): the cycle thread (`joshua-inference`) at
  `control_rate_hz` in TIMER mode, or inline in the trigger callback on an internal
  `<name>_cycle` node in ON_MESSAGE mode; the rate cap and `max_cycles`; the chunk queue; the
  watchdog on the model call in flight (`model_deadline_ms`).
* **commands** (`joshua.ros.commands.NodeCommands`): the motion guard (`joshua.ros.guard`:
  position clip, per-joint step limit) and the command publisher, which `enable_control: false`
  never creates.
* **diagnostics** (`joshua.ros.diagnostics.NodeDiagnostics`): state, last problem, throttled log
  lines and the 1 Hz `/diagnostics` status.

One cycle (`InferenceNode._cycle`): fresh inputs → `Observation` → `model.forward` and its output
check in one guarded region (`joshua.ros.cycle.run_cycle`), timed by the watchdog → inputs still
fresh → the guarded command. Chunked models (`{"action_chunk": (T, D)}`): a
`trajectory_msgs/JointTrajectory` output sends the whole chunk as one message (point i at
(i+1)/control_rate_hz, cut to `max_chunk_age_ms`); `Float64MultiArray` / `JointState` outputs send
row 0 at once and queue the rest, drained one action per 1/control_rate_hz. A new chunk replaces
the queue; in TIMER mode the model only runs when the queue is empty. Inputs are checked before
every drained action too.

Safety (docs/safety.md has every rule): stale inputs skip the cycle with a reason (counted,
throttled warning, `/diagnostics`), drop the queue and re-anchor the step limit on the measured
position. A new episode on `ai.model.episode_topic` (`joshua.ros.resets`) does the same, discards a
result computed before it, and waits for inputs observed after it. A model exception or malformed
output is counted and the node keeps cycling; a model call past `model_deadline_ms` turns
`/diagnostics` ERROR at once and its result is dropped. A crashed cycle thread stops all commands
and is recorded in `stats.fatal` (infer.py exits 3). The runner
that starts ROS 2, the sim robot and this node for infer.py is `joshua.inference.run_node`.
"""

from __future__ import annotations

import collections
import contextlib
import logging
import time
from typing import Any

from joshua.config.validate import DEFAULT_MAX_INPUT_AGE_MS, DEFAULT_MODEL_DEADLINE_MS
from joshua.models.base import ModelBase
from joshua.models.registry import build_model, model_type_name
from joshua.proto import joshua_pb2
from joshua.ros import io as rosio
from joshua.ros.commands import TRAJECTORY, NodeCommands
from joshua.ros.cycle import CycleStats, run_cycle
from joshua.ros.diagnostics import NodeDiagnostics, Throttle, log_guard_settings
from joshua.ros.inputs import NodeInputs, joint_names_of
from joshua.ros.resets import EpisodeResets
from joshua.ros.schedule import WATCHDOG_PERIOD_S, ChunkQueue, CycleScheduler, ModelWatchdog
from joshua.ros.sync import Entry

log = logging.getLogger("joshua.ros.inference")

ModelConfig = joshua_pb2.ModelConfig
DEFAULT_NODE_NAME = "joshua_inference"
LATENCY_WINDOW = 100_000  # cycles kept for the summary's percentiles

try:  # the node class needs rclpy; the module stays importable (docs, type checks) without it
    from rclpy.node import Node as _Node
except ImportError:  # pragma: no cover - exercised only where the ros extra is missing
    _Node = object  # type: ignore[assignment,misc]


def _ms(model: joshua_pb2.ModelConfig, field: str, default_ms: float) -> float:
    """A ModelConfig millisecond setting in seconds; `default_ms` when unset (0 stays 0: off)."""
    return (getattr(model, field) if model.HasField(field) else default_ms) / 1000.0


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
        self.stats = stats = CycleStats()
        # Bounded: a node may run for days; percentiles are over the most recent cycles.
        stats.latencies = collections.deque(maxlen=LATENCY_WINDOW)  # type: ignore[assignment]
        stats.input_latencies = collections.deque(maxlen=LATENCY_WINDOW)  # type: ignore[assignment]
        self.joint_names = joint_names_of(config)
        self.action_dim = mc.action_dim or len(self.joint_names)
        self._owns_model = model is None
        self.model = model if model is not None else build_model(mc)
        # finalize() fills these; the fallbacks keep a hand-built config on the safe defaults too
        self.max_age_s = _ms(mc, "max_input_age_ms", DEFAULT_MAX_INPUT_AGE_MS)
        self.chunk_age_s = _ms(mc, "max_chunk_age_ms", self.max_age_s * 1e3)
        self.deadline_s = _ms(mc, "model_deadline_ms", DEFAULT_MODEL_DEADLINE_MS)
        self.period_s = 1.0 / (mc.control_rate_hz or 30.0)
        self.on_message = mc.trigger == ModelConfig.ON_MESSAGE
        self.trigger_topic = mc.trigger_topic
        self.enable_control = bool(mc.enable_control)
        throttle = Throttle(log_period_s)

        self.inputs = NodeInputs(
            config, self.joint_names, stats=stats, throttle=throttle, clock=self.now, max_age_s=self.max_age_s
        )
        self.cache, self.specs, self.required = self.inputs.cache, self.inputs.specs, self.inputs.required
        self.queue = ChunkQueue(stats, self.chunk_age_s, self.now)
        self.watchdog = ModelWatchdog(
            self.deadline_s, stats, on_hung=lambda reason: self.diagnostics.problem(reason, level="error")
        )
        self.scheduler = CycleScheduler(
            node_name=node_name, context=context, on_message=self.on_message, trigger_topic=self.trigger_topic,
            cache=self.cache, queue=self.queue, period_s=self.period_s, max_cycles=max_cycles, stats=stats,
            cycle=self._cycle, drain=self._drain, on_crash=self._crashed,
        )
        self.done = self.scheduler.done  # set when max_cycles is reached or the node stops
        trigger = None
        if self.scheduler.cycle_node is not None:
            trigger = (self.scheduler.cycle_node, self.trigger_topic, self.scheduler.trigger)
        self.inputs.subscribe(self, MutuallyExclusiveCallbackGroup(), trigger)
        self.resets: EpisodeResets | None = None
        if mc.episode_topic:
            self.resets = EpisodeResets(self, mc.episode_topic, clock=self.now, throttle=throttle)
        self._epoch = 0  # the reset epoch the node last acted in
        self._episode_lock = self.resets.lock if self.resets is not None else contextlib.nullcontext()

        self.commands = NodeCommands(
            self, config, self.joint_names, stats=stats, throttle=throttle, clock=self.now,
            measured=self.inputs.measured, on_refused=lambda reason: self.diagnostics.problem(reason),
            period_s=self.period_s, chunk_age_s=self.chunk_age_s, reference_topic=self.inputs.joint_topic,
        )
        self.limiter = self.commands.limiter
        if len(config.robot.joints):
            self.model.set_joint_limits(self.limiter.lower, self.limiter.upper)
        self._trace_pub = None
        if publish_trace:
            from rclpy.qos import QoSProfile
            from std_msgs.msg import Header

            self._header = Header
            self._trace_pub = self.create_publisher(Header, "~/trace", QoSProfile(depth=100))

        self.diagnostics = NodeDiagnostics(
            self, status_name=f"{self.get_name()}: {model_type_name(mc.type)}",
            hardware_id=config.robot.name, stats=stats, throttle=throttle,
            enable_control=self.enable_control, settings=self._diagnostic_settings,
            hung_now=self.watchdog.overdue,
        )
        if self.deadline_s:
            self.create_timer(WATCHDOG_PERIOD_S, self.watchdog.check, callback_group=self.diagnostics.group)
        log_guard_settings(config, self.max_age_s, self.chunk_age_s, self.deadline_s)

    def now(self) -> float:
        """The node clock in seconds (ROS time: the wall clock, or /clock with use_sim_time)."""
        clock = self._ros_clock
        if clock.ros_time_is_active:
            return clock.now().nanoseconds * 1e-9
        return time.time()  # what ROS time is without sim time, at a quarter of the cost

    # -- life cycle ----------------------------------------------------------------------------

    def start(self) -> None:
        """Start the cycle thread (the executor must be spinning the node already or soon)."""
        if self.scheduler.thread is None:
            self.diagnostics.state = "running"
            self.scheduler.start()

    def stop(self, timeout_s: float = 1.0) -> None:
        """Stop the cycle thread; waits up to timeout_s for a model call in flight."""
        self.scheduler.stop(timeout_s)
        self.watchdog.finish()  # a call still hung at the end of the run is a timeout too
        self.diagnostics.stopped()
        self.done.set()

    def destroy_node(self) -> None:
        self.stop()
        self.scheduler.destroy()
        if self._owns_model:
            try:
                self.model.close()
            except Exception:
                log.exception("model.close failed")
        super().destroy_node()

    def _crashed(self, err: BaseException) -> None:
        """The cycle thread died: no more commands. Recorded in stats.fatal, so the run exits non-zero."""
        self.stats.fatal = f"inference thread crashed: {type(err).__name__}: {err}"
        log.error("%s; no more commands are sent", self.stats.fatal, exc_info=err)
        self.diagnostics.crashed(self.stats.fatal)

    # -- one cycle (the cycle thread) ----------------------------------------------------------

    def _cycle(self, trigger_stamp: float | None = None) -> bool:
        """One model cycle. True when something was published (or would be, enable_control off)."""
        self._same_episode()
        entries, reason = self._fresh_inputs()
        if reason:
            return False
        observed_at = self.inputs.observed_at(entries)
        if self.resets is not None and observed_at < self.resets.since:
            self.stats.reset_waits += 1  # the frames cached before the reset show the last episode
            return False
        observation = self.inputs.observation(entries)
        self.watchdog.begin()
        try:
            output = run_cycle(self.model, self.action_dim, observation, self.stats, on_error=self._model_error)
        finally:
            self.watchdog.end()
        if output is None:
            if self.stats.skip_reasons:
                self.diagnostics.problem(next(reversed(self.stats.skip_reasons)), level="warning")
            return False
        missed = self.watchdog.returned_late()
        if missed:
            return self._refuse(
                f"model past its deadline ({missed * 1e3:.0f} ms, model_deadline_ms): result discarded", "error"
            )
        if self.max_age_s and self.now() - observed_at > self.max_age_s:  # the world moved meanwhile
            self.stats.stale_after_inference += 1
            return self._refuse(
                "stale after inference (observation older than "
                f"{self.max_age_s * 1e3:.0f} ms when the model returned)"
            )
        with self._episode_lock:  # no command for an episode that ended while the model ran
            if not self._same_episode():
                self.stats.reset_discarded += 1
                return False
            if self.commands.output_type == TRAJECTORY:
                points = output.chunk if output.chunk is not None else output.actions[None]
                sent = self.commands.trajectory(points, observed_at)
            elif output.chunk is not None:
                self.queue.replace(output.chunk[1:], observed_at)
                sent = self.commands.action(output.chunk[0])
            else:
                sent = self.commands.action(output.actions)
        if not sent:
            return False
        if trigger_stamp is not None:
            self.stats.input_latencies.append(max(0.0, self.now() - trigger_stamp))
        if self._trace_pub is not None:
            self._trace_pub.publish(
                self._header(stamp=rosio.to_stamp(trigger_stamp or 0.0), frame_id=str(self.stats.cycles))
            )
        self.diagnostics.running()
        return True

    def _drain(self) -> None:
        """One queued chunk action, if the inputs are still fresh and the chunk is not too old."""
        _, reason = self._fresh_inputs()
        if reason:
            return
        with self._episode_lock:
            if not self._same_episode():
                return
            action = self.queue.pop()
            if action is not None:
                self.commands.action(action)

    def _same_episode(self) -> bool:
        """False when an episode began since the node last acted: it halts then (drops the queue,
        limits the next step from the measured position) and acts in the new episode from now on."""
        if self.resets is None or self.resets.epoch == self._epoch:
            return True
        self._epoch = self.resets.epoch
        self.stats.episode_resets += 1
        self._halt()
        return False

    def _fresh_inputs(self) -> tuple[dict[str, Entry], str]:
        entries, reason, ages = self.inputs.fresh()
        if reason:
            self.diagnostics.problem(reason, level="warning", detail=ages)
            self._halt()
        return entries, reason

    def _refuse(self, reason: str, level: str = "warning") -> bool:
        """The model's result is not sent, for `reason`: counted, halted, reported. Always False."""
        self.stats.skip(reason)
        self._halt()
        self.diagnostics.problem(reason, level=level)
        return False

    def _halt(self) -> None:
        """Stop commanding: drop the queue and re-anchor the next command on the measured position
        (while nothing was commanded the robot may have been moved, or may still be moving)."""
        self.commands.halt()
        self.queue.discard()

    def _model_error(self, err: BaseException) -> None:
        self.diagnostics.problem(f"model error: {type(err).__name__}", level="error", exc=err)

    # -- diagnostics ---------------------------------------------------------------------------

    def _diagnostic_settings(self) -> dict[str, Any]:
        return {
            "queued_actions": self.queue_length(),
            "max_input_age_ms": round(self.max_age_s * 1e3, 3) if self.max_age_s else "off",
            "model_deadline_ms": round(self.deadline_s * 1e3, 3) if self.deadline_s else "off",
        }

    def publish_diagnostics(self) -> None:
        self.diagnostics.publish()

    def queue_length(self) -> int:
        return len(self.queue)
