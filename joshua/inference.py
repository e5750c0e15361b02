"""The AI_INFERENCE runner: the dry run on synthetic observations, or the ROS 2 inference node.

Both drive the model through `joshua.ros.cycle.run_cycle` and the motion guard (`joshua.ros.guard`:
position clip, step limits) and print the same `CycleStats` summary (docs/safety.md). This module
is the application layer: it may start ROS; nothing in `joshua.ros` or below imports it.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import numpy as np

from joshua.models.base import ModelBase
from joshua.models.observation import Observation
from joshua.models.registry import build_model
from joshua.proto import joshua_pb2
from joshua.ros.cycle import CycleStats, run_cycle
from joshua.ros.guard import MotionLimiter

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
    if stats.fatal:
        log.error("inference failed: %s", stats.fatal)
        raise SystemExit(EXIT_RUNTIME_FAILURE)
    return stats
