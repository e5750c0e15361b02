"""The AI_INFERENCE runner: the dry run on synthetic observations, or the ROS 2 inference node.

Both drive the model through `joshua.ros.cycle.run_cycle` and the motion guard (`joshua.ros.guard`:
position clip, step limits) and print the same `CycleStats` summary (docs/safety.md). `run_node`
owns the process around the node (`joshua.ros.inference_node.InferenceNode`): the ROS 2 context
and executor, SIGINT/SIGTERM (it stops within a second and returns the stats), the simulated robot
(`joshua.ros.sim_process`) and the task metrics its run reports. This module is the application
layer: it may start ROS; nothing in `joshua.ros` or below imports it.
"""

from __future__ import annotations

import gc
import json
import logging
import signal
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from joshua.models.base import ModelBase
from joshua.models.observation import Observation
from joshua.models.registry import build_model, model_type_name
from joshua.proto import joshua_pb2
from joshua.ros import qos as rosqos
from joshua.ros import transport
from joshua.ros.cycle import CycleStats, run_cycle
from joshua.ros.executors import make_executor, spin_until
from joshua.ros.guard import MotionLimiter
from joshua.ros.resets import episode_status
from joshua.ros.sim_process import SimProcess

if TYPE_CHECKING:
    from joshua.ros.inference_node import InferenceNode

log = logging.getLogger(__name__)

EXIT_RUNTIME_FAILURE = 3  # the run failed at run time (crashed inference thread); 2 is a config error


def synthetic_observation(config: joshua_pb2.SystemConfig, rng: np.random.Generator) -> Observation:
    """An Observation shaped like the configured robot's: joints at rest, noise images, the task."""
    joints = config.robot.joints
    now = time.time()
    images = {
        cam.name: rng.integers(0, 256, size=(cam.height or 64, cam.width or 64, 3), dtype=np.uint8)
        for cam in config.robot.cameras
    }
    return Observation(
        images=images,
        joint_names=[j.name for j in joints],
        joint_positions=np.array([j.default_position for j in joints]),
        joint_velocities=np.zeros(len(joints)),
        joint_efforts=np.zeros(len(joints)),
        task=config.ai.data_store.metadata.get("task", "") or "dry run",
        stamps={"synthetic": now},
    )


def run_dry(config: joshua_pb2.SystemConfig, model: ModelBase | None = None) -> CycleStats:
    """Drive the model on synthetic observations at the control rate; print what would be published
    (after the same position and step limits the node applies, from the joints' default positions)."""
    model = model or build_model(config.ai.model)
    limiter = MotionLimiter.from_config(config)
    action_dim = config.ai.model.action_dim
    stats = CycleStats()
    rng = np.random.default_rng(config.ai.model.seed)
    period = 1.0 / config.ai.model.control_rate_hz
    max_cycles = config.run.max_cycles or (0 if config.run.duration_s else 10)
    deadline = time.monotonic() + config.run.duration_s if config.run.duration_s else float("inf")
    next_tick = time.monotonic()
    try:
        while time.monotonic() < deadline and not (max_cycles and stats.cycles >= max_cycles):
            observation = synthetic_observation(config, rng)
            output = run_cycle(model, action_dim, observation, stats)
            if output is not None:
                command = limiter.command(output.actions, time.monotonic(), observation.joint_positions)
                if command is not None:
                    stats.step_limited += command.limited
                    stats.position_clipped += command.clipped
                    stats.max_step = max(stats.max_step, command.max_step)
                    if config.ai.model.enable_control:
                        stats.actions_published += 1
                    log.info(
                        "%s %s: %s",
                        "publish" if config.ai.model.enable_control else "would publish (enable_control=false)",
                        config.ai.model.output_topic,
                        np.array2string(command.positions, precision=3),
                    )
            next_tick += period
            time.sleep(max(0.0, next_tick - time.monotonic()))
    except KeyboardInterrupt:
        log.info("interrupted")
    finally:
        model.close()
    return stats


def run_inference(config: joshua_pb2.SystemConfig) -> CycleStats:
    """AI_INFERENCE entry: the dry run, or the ROS 2 node (with the simulated robot if asked)."""
    stats = run_dry(config) if config.run.dry_run else run_node(config)
    stats.print_summary()
    if config.run.output_dir:  # machine-readable twin of the table, beside system_config.pbtxt
        path = Path(config.run.output_dir) / "summary.json"
        path.write_text(json.dumps(stats.summary(), indent=2) + "\n")
        log.info("summary: %s", path)
    if stats.fatal:
        log.error("inference failed: %s", stats.fatal)
        raise SystemExit(EXIT_RUNTIME_FAILURE)
    return stats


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

    from joshua.ros.inference_node import InferenceNode

    stop = threading.Event()
    received: dict = {}
    previous = _install_signal_handlers(stop, received)
    transport.configure()  # before the first participant (and inherited by the sim subprocess)
    context = rclpy.Context()
    rclpy.init(context=context)
    sim = node = executor = spinner = None
    spinning = threading.Event()  # set: the input executor's thread stops
    stats = CycleStats()
    episodes: dict[int, dict] = {}
    watch = None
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
        topic = config.robot.sim.episode_topic if config.robot.HasField("sim") else ""
        if topic:
            watch = _EpisodeWatch(node, topic, counting=sim is not None)
            episodes = watch.seen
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
            if watch is not None:
                watch.counting = True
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


class _EpisodeWatch:
    """The sim's episode verdicts (robot.sim.episode_topic, JSON per state change), by episode.

    The topic is latched (`rosqos.status_qos`), so a verdict published before discovery matched
    the subscription still arrives. A sim this run started judges only this run's episodes; from a
    sim that outlives runs, what arrives before the node starts commanding (the latched status of
    an earlier run) is left out: `counting` is set when the node starts.
    """

    def __init__(self, node: InferenceNode, topic: str, *, counting: bool):
        from std_msgs.msg import String

        self.topic = topic
        self.seen: dict[int, dict] = {}
        self.counting = counting
        node.create_subscription(String, topic, self._on_status, rosqos.status_qos(rosqos.COMMAND_DEPTH))

    def _on_status(self, msg) -> None:
        if not self.counting:
            return
        try:
            status = episode_status(msg.data)
        except ValueError as err:
            log.debug("unreadable episode status on %s (%s): %r", self.topic, err, msg.data[:200])
            return
        self.seen[status["episode"]] = status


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
