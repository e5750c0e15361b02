"""Inference runtime shared by every driver: action safety, cycle statistics, and the dry run.

The ROS 2 node (`joshua.ros.inference_node`) and the synthetic dry-run loop below use the same
`ActionGuard` and `CycleStats`, so the rules (clip to joint limits, drop non-finite actions, count
model errors) and the printed summary are identical whichever way the pipeline is driven.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from joshua.models.base import ModelBase
from joshua.models.observation import Observation
from joshua.models.registry import build_model
from joshua.proto import joshua_pb2

log = logging.getLogger(__name__)


class ActionGuard:
    """Make a model's action safe to publish: right shape, finite, inside the joint limits."""

    def __init__(self, lower: np.ndarray | None, upper: np.ndarray | None, action_dim: int):
        self.lower = None if lower is None else np.asarray(lower, dtype=np.float64)
        self.upper = None if upper is None else np.asarray(upper, dtype=np.float64)
        self.action_dim = action_dim

    @classmethod
    def from_config(cls, config: joshua_pb2.SystemConfig) -> ActionGuard:
        joints = config.robot.joints
        if len(joints):
            return cls(
                np.array([j.lower for j in joints]),
                np.array([j.upper for j in joints]),
                config.ai.model.action_dim,
            )
        return cls(None, None, config.ai.model.action_dim)

    def check(self, actions: np.ndarray) -> tuple[np.ndarray | None, str]:
        """(safe actions, "") or (None, reason). Works on one action (D,) or a chunk (T, D)."""
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape[-1:] != (self.action_dim,):
            return None, f"action shape {actions.shape} does not end in action_dim {self.action_dim}"
        if not np.all(np.isfinite(actions)):
            return None, "non-finite action (NaN/inf)"
        if self.lower is not None:
            actions = np.clip(actions, self.lower, self.upper)
        return actions, ""


@dataclass
class CycleStats:
    """Counters and latencies (seconds) of one inference run, summarised at the end."""

    cycles: int = 0
    actions_published: int = 0
    skipped: int = 0
    dropped_nonfinite: int = 0
    model_errors: int = 0
    latencies: list[float] = field(default_factory=list)
    skip_reasons: dict[str, int] = field(default_factory=dict)
    # Filled by the ROS 2 node (joshua.ros.inference_node); shown in the summary only when non-zero.
    missed_ticks: int = 0              # timer ticks lost because a cycle overran the control period
    rejected_messages: int = 0         # malformed input messages dropped before reaching the model
    chunk_actions_discarded: int = 0   # queued chunk actions replaced by a newer chunk / dropped on stale input
    input_latencies: list[float] = field(default_factory=list)  # trigger message stamp → action published

    def skip(self, reason: str) -> None:
        self.skipped += 1
        self.skip_reasons[reason] = self.skip_reasons.get(reason, 0) + 1

    def percentile_ms(self, q: float) -> float:
        return float(np.percentile(self.latencies, q) * 1e3) if self.latencies else float("nan")

    def summary(self) -> dict[str, float | int]:
        summary: dict[str, float | int] = {
            "cycles": self.cycles,
            "actions": self.actions_published,
            "skipped": self.skipped,
            "dropped_nonfinite": self.dropped_nonfinite,
            "model_errors": self.model_errors,
            "latency_p50_ms": round(self.percentile_ms(50), 4),
            "latency_p99_ms": round(self.percentile_ms(99), 4),
        }
        for key in ("missed_ticks", "rejected_messages", "chunk_actions_discarded"):
            if getattr(self, key):
                summary[key] = getattr(self, key)
        if self.input_latencies:
            summary["input_to_publish_p50_ms"] = round(float(np.percentile(self.input_latencies, 50) * 1e3), 4)
            summary["input_to_publish_p99_ms"] = round(float(np.percentile(self.input_latencies, 99) * 1e3), 4)
        return summary

    def print_summary(self, title: str = "inference summary") -> None:
        from rich.console import Console
        from rich.table import Table

        table = Table(title=title)
        table.add_column("metric")
        table.add_column("value", justify="right")
        for key, value in self.summary().items():
            table.add_row(key, f"{value}")
        for reason, count in self.skip_reasons.items():
            table.add_row(f"skipped: {reason}", str(count))
        Console().print(table)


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


def run_cycle(
    model: ModelBase,
    guard: ActionGuard,
    observation: Observation,
    stats: CycleStats,
    on_error: Callable[[BaseException], None] | None = None,
) -> dict | None:
    """One cycle: forward, guard, count. Returns the safe output dict or None (reason counted).

    A model exception is counted in `stats.model_errors` and passed to `on_error` (default: logged
    with its traceback), so a node can throttle its logging of a model that fails every cycle.
    """
    start = time.perf_counter()
    stats.cycles += 1
    try:
        output = model.forward(observation)
        if not isinstance(output, dict) or "actions" not in output:
            raise TypeError(f"model output must be a dict with 'actions', got {type(output).__name__}")
    except Exception as err:  # a model bug must not stop the robot's node; it is logged and counted
        stats.model_errors += 1
        if on_error is None:
            log.exception("model forward failed (cycle %d)", stats.cycles)
        else:
            on_error(err)
        return None
    actions, reason = guard.check(output["actions"])
    if actions is None:
        stats.dropped_nonfinite += "non-finite" in reason
        stats.skip(reason)
        return None
    safe = dict(output, actions=actions)
    if "action_chunk" in output:
        chunk, reason = guard.check(output["action_chunk"])
        if chunk is None:
            stats.dropped_nonfinite += "non-finite" in reason
            stats.skip(reason)
            return None
        safe["action_chunk"] = chunk
    stats.latencies.append(time.perf_counter() - start)
    return safe


def run_dry(config: joshua_pb2.SystemConfig, model: ModelBase | None = None) -> CycleStats:
    """Drive the model on synthetic observations at the control rate; print what would be published."""
    model = model or build_model(config.ai.model)
    guard = ActionGuard.from_config(config)
    stats = CycleStats()
    rng = np.random.default_rng(config.ai.model.seed)
    period = 1.0 / config.ai.model.control_rate_hz
    max_cycles = config.run.max_cycles or (0 if config.run.duration_s else 10)
    deadline = time.monotonic() + config.run.duration_s if config.run.duration_s else float("inf")
    next_tick = time.monotonic()
    try:
        while time.monotonic() < deadline and not (max_cycles and stats.cycles >= max_cycles):
            output = run_cycle(model, guard, synthetic_observation(config, rng), stats)
            if output is not None:
                if config.ai.model.enable_control:
                    stats.actions_published += 1
                log.info(
                    "%s %s: %s",
                    "publish" if config.ai.model.enable_control else "would publish (enable_control=false)",
                    config.ai.model.output_topic,
                    np.array2string(output["actions"], precision=3),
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
    if config.run.dry_run:
        stats = run_dry(config)
    else:
        from joshua.ros.inference_node import run_node

        stats = run_node(config)
    stats.print_summary()
    if config.run.output_dir:  # machine-readable twin of the table, beside system_config.pbtxt
        path = Path(config.run.output_dir) / "summary.json"
        path.write_text(json.dumps(stats.summary(), indent=2) + "\n")
        log.info("summary: %s", path)
    return stats
