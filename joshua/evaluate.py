"""Closed-loop evaluation (operation mode EVALUATION, `python eval.py`): N episodes of any registered
model driving the simulated robot through the ROS 2 inference node, the way it would drive a real
one. LeRobot's `lerobot-eval` plays the same role for gym envs; this one goes through ROS.

Three processes, as on a robot: the sim robot (`joshua.ros.sim_robot`, episodes of
`robot.sim.episode_task`), the inference node (`python -m joshua --config`, AI_INFERENCE on the
same config) and this evaluator, a small rclpy node that resets each episode through
`robot.sim.reset_service` (episode i draws its box and goal from seed + i) and waits for the sim's
verdict on `robot.sim.episode_topic`. The run dir gets `eval_summary.json` (success rate with its
Wilson 95 % interval, time to success, control latency p50/p99 from the node's summary, every
episode), the sim's front-camera video of the first `ai.evaluation.videos` episodes, and one MLflow
run holding all of it (params: the SystemConfig).
"""

from __future__ import annotations

import json
import logging
import math
import signal
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

from joshua.config import save_pbtxt
from joshua.proto import joshua_pb2

log = logging.getLogger(__name__)

DEFAULT_EPISODES = 10
DEFAULT_READY_S = 120.0


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate (sound at 0 % and 100 %, unlike the normal one)."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


class _Evaluator:
    """The evaluator's rclpy node: episode resets, verdicts, and the node's first command."""

    def __init__(self, config: joshua_pb2.SystemConfig, context: Any):
        from rclpy.node import Node
        from std_msgs.msg import Float64MultiArray, String
        from std_srvs.srv import Trigger

        from joshua.ros import qos as rosqos

        self.node = Node("evaluator", context=context)
        sim = config.robot.sim
        self.reset = self.node.create_client(Trigger, sim.reset_service)
        self._trigger = Trigger
        self._cond = threading.Condition()
        self.latest: dict[int, dict[str, Any]] = {}
        self.commands = 0
        self.topic = sim.episode_topic
        # latched: a verdict published before discovery matched this subscription still arrives
        self.node.create_subscription(String, sim.episode_topic, self._on_episode,
                                      rosqos.status_qos(rosqos.COMMAND_DEPTH))
        self.node.create_subscription(Float64MultiArray, config.ai.model.output_topic or "/action_commands",
                                      self._on_command, 10)

    def _on_episode(self, msg: Any) -> None:
        from joshua.ros.resets import episode_status

        try:
            status = episode_status(msg.data)
        except ValueError as err:
            log.warning("unreadable episode status on %s (%s): %r", self.topic, err, msg.data[:200])
            return
        with self._cond:
            self.latest[status["episode"]] = status
            self._cond.notify_all()

    def _on_command(self, _msg: Any) -> None:
        with self._cond:
            self.commands += 1
            self._cond.notify_all()

    def wait(self, predicate, timeout_s: float) -> bool:
        with self._cond:
            return self._cond.wait_for(predicate, timeout_s)

    def new_episode(self, timeout_s: float = 10.0) -> dict[str, Any]:
        if not self.reset.wait_for_service(timeout_sec=timeout_s):
            raise RuntimeError(f"no reset service {self.reset.srv_name} (is the sim robot running episodes?)")
        future = self.reset.call_async(self._trigger.Request())
        deadline = time.monotonic() + timeout_s
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        if not future.done() or not future.result().success:
            raise RuntimeError(f"{self.reset.srv_name} did not start an episode")
        return json.loads(future.result().message)


def _start_node(config: joshua_pb2.SystemConfig, out: Path) -> subprocess.Popen:
    """The inference node as its own process, on this config with the sim left to us."""
    node_config = joshua_pb2.SystemConfig()
    node_config.CopyFrom(config)
    node_config.operation_mode = joshua_pb2.AI_INFERENCE
    node_config.run.with_sim = False
    node_config.run.duration_s = 0
    node_config.run.output_dir = str(out / "node")
    node_config.ai.model.enable_control = True
    node_config.ai.ClearField("evaluation")
    node_config.ai.ClearField("tracking")
    (out / "node").mkdir(parents=True, exist_ok=True)
    path = save_pbtxt(node_config, out / "node_config.pbtxt")
    logf = open(out / "node.log", "w")  # noqa: SIM115 - the process owns it until it exits
    return subprocess.Popen([sys.executable, "-m", "joshua", "--config", str(path)], stdout=logf,
                            stderr=subprocess.STDOUT, start_new_session=True)


def run_evaluation(config: joshua_pb2.SystemConfig) -> dict[str, Any]:
    import rclpy

    from joshua.ros import transport
    from joshua.ros.executors import make_executor, spin_until
    from joshua.ros.sim_process import SimProcess
    from joshua.tracking import make_tracker

    ev = config.ai.evaluation
    episodes = int(ev.episodes or DEFAULT_EPISODES)
    out = Path(config.run.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    sim_cfg = joshua_pb2.SystemConfig()
    sim_cfg.CopyFrom(config)
    sim_cfg.robot.sim.seed = int(ev.seed)
    from joshua.control.episodes import task_episode_settings

    episode_s = float(config.robot.sim.episode_s or task_episode_settings(config.robot.sim.episode_task)["episode_s"])
    transport.configure()
    results: list[dict[str, Any]] = []
    sim = node_proc = None
    context = rclpy.Context()
    rclpy.init(context=context)
    evaluator = executor = None
    spinning = threading.Event()
    with make_tracker(config) as tracker:
        try:
            # from the node's first command (1 s of pre-roll): episode 1 starts then, not after the model's load
            sim = SimProcess(sim_cfg, video=ev.videos > 0, video_seconds=(ev.videos or 0) * (episode_s + 0.5) + 5,
                             video_from_first_command=True)
            node_proc = _start_node(config, out)
            evaluator = _Evaluator(config, context)
            executor = make_executor(context)
            executor.add_node(evaluator.node)
            threading.Thread(target=spin_until, args=(executor, spinning), daemon=True).start()
            ready_s = float(ev.ready_timeout_s or DEFAULT_READY_S)
            log.info("evaluation: %d episodes of %s on %s; waiting for the node's first command (≤ %.0f s)",
                     episodes, joshua_pb2.ModelType.Name(config.ai.model.type), config.robot.sim.episode_task, ready_s)
            if not evaluator.wait(lambda: evaluator.commands > 0 or node_proc.poll() is not None or not sim.alive(),
                                  ready_s) or evaluator.commands == 0:
                raise RuntimeError(f"the inference node sent no command in {ready_s:.0f} s (see {out / 'node.log'})")
            for i in range(episodes):
                start = evaluator.new_episode()
                k = int(start["episode"])
                if not evaluator.wait(lambda k=k: evaluator.latest.get(k, {}).get("state", "running") != "running",
                                      episode_s + 10.0):
                    raise RuntimeError(f"episode {k}: no verdict from the sim within {episode_s + 10:.0f} s")
                status = evaluator.latest[k]
                results.append(status)
                tracker.log_metrics({"episode/success": float(status["success"]),
                                     "episode/final_distance": float(status["distance"])}, step=i)
                done = sum(r["success"] for r in results)
                log.info("episode %d/%d (seed %d): %s, box %.3f m from the goal  [%d/%d succeeded]", i + 1,
                         episodes, status["seed"], status["state"], status["distance"], done, len(results))
                if node_proc.poll() is not None:
                    raise RuntimeError(f"the inference node exited (code {node_proc.returncode}; see {out / 'node.log'})")
        finally:
            if node_proc is not None and node_proc.poll() is None:
                node_proc.send_signal(signal.SIGINT)
                try:
                    node_proc.wait(15)
                except subprocess.TimeoutExpired:
                    node_proc.kill()
            spinning.set()
            if executor is not None:
                executor.wake()
                executor.shutdown(timeout_sec=1.0)
            if evaluator is not None:
                evaluator.node.destroy_node()
            context.try_shutdown()
            if sim is not None:
                sim.stop()
        summary = summarize(results, out)
        (out / "eval_summary.json").write_text(json.dumps(summary, indent=1) + "\n")
        tracker.log_metrics({k: v for k, v in summary.items() if isinstance(v, (int, float)) and v is not None}, step=episodes)
        for artifact in (out / "eval_summary.json", out / "sim_front.mp4", out / "node" / "summary.json"):
            if artifact.exists():
                tracker.log_artifact(str(artifact), "evaluation")
    log.info("evaluation: success %.2f (95 %% CI %.2f–%.2f) over %d episodes; latency p50 %s ms, p99 %s ms; %s",
             summary["success_rate"], *summary["success_ci95"], summary["episodes"],
             summary.get("latency_p50_ms"), summary.get("latency_p99_ms"), out / "eval_summary.json")
    return summary


def summarize(results: list[dict[str, Any]], out: Path) -> dict[str, Any]:
    n = len(results)
    wins = sum(bool(r["success"]) for r in results)
    times = [r["time_to_success_s"] for r in results if r.get("time_to_success_s") is not None]
    summary: dict[str, Any] = {
        "episodes": n, "successes": wins, "success_rate": wins / n if n else 0.0,
        "success_ci95": list(wilson_interval(wins, n)),
        "time_to_success_s_median": statistics.median(times) if times else None,
        "final_distance_m_median": statistics.median(r["distance"] for r in results) if results else None,
        "per_episode": results,
    }
    node_summary = out / "node" / "summary.json"
    if node_summary.exists():
        node = json.loads(node_summary.read_text())
        summary["node"] = node
        for key in ("latency_p50_ms", "latency_p99_ms", "input_to_publish_p50_ms", "input_to_publish_p99_ms"):
            summary[key] = node.get(key)
    return summary
