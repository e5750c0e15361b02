"""The inference node's output: every command passes the motion guard, then goes out on the wire.

`NodeCommands` owns the `MotionLimiter` (`joshua.ros.guard`: position clip, per-joint step limit)
and the command publisher. With `enable_control: false` no publisher exists at all: commands are
still guarded and counted, and logged (throttled) instead of sent. A command the guard cannot
limit (velocity limits set, but neither a previous command nor a measured position to step from)
is not sent; `on_refused` gets the reason.

A `trajectory_msgs/JointTrajectory` carries a whole chunk: point i at (i+1)/control_rate_hz. The
controller plays it after the node has stopped sending, so only the points reached while the
observation is younger than `max_chunk_age_ms` go out (at least one).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from joshua.proto import joshua_pb2
from joshua.ros import io as rosio
from joshua.ros import qos as rosqos
from joshua.ros.cycle import CycleStats
from joshua.ros.diagnostics import Throttle
from joshua.ros.guard import Limited, MotionLimiter

log = logging.getLogger("joshua.ros.inference")

FLOAT_ARRAY = "std_msgs/Float64MultiArray"
TRAJECTORY = "trajectory_msgs/JointTrajectory"
JOINT_STATE = "sensor_msgs/JointState"


class NodeCommands:
    """Guard, encode and publish (or, with enable_control off, log) one command or trajectory."""

    def __init__(
        self,
        node: Any,
        config: joshua_pb2.SystemConfig,
        joint_names: list[str],
        *,
        stats: CycleStats,
        throttle: Throttle,
        clock: Callable[[], float],
        measured: Callable[[], np.ndarray | None],
        on_refused: Callable[[str], None],
        period_s: float,
        chunk_age_s: float,
        reference_topic: str | None,
    ):
        mc = config.ai.model
        self.limiter = MotionLimiter.from_config(config)
        self.joint_names = joint_names
        self.output_type = mc.output_msg_type or FLOAT_ARRAY
        self.output_topic = mc.output_topic
        self.period_s = period_s
        self.chunk_age_s = chunk_age_s
        self._stats = stats
        self._throttle = throttle
        self._now = clock
        self._measured = measured
        self._on_refused = on_refused
        self._reference_topic = reference_topic
        self.publisher = None
        if mc.enable_control:
            self.publisher = node.create_publisher(
                rosio.message_class(self.output_type), mc.output_topic, rosqos.command_qos(mc.output_qos)
            )

    def halt(self) -> None:
        """The node stopped commanding: the next command is limited from the measured position."""
        self.limiter.reset()

    def action(self, action: np.ndarray) -> bool:
        """One (D,) action, guarded. False when the guard refused to send anything."""
        command = self.limiter.command(action, time.monotonic(), self._measured())
        if not self._guarded(command):
            return False
        positions = command.positions
        if self.output_type == JOINT_STATE:
            msg = rosio.arrays_to_joint_state(self.joint_names, positions, stamp=self._now())
        elif self.output_type == TRAJECTORY:
            msg = rosio.chunk_to_joint_trajectory(positions[None], self.joint_names, self.period_s)
        else:
            msg = rosio.array_to_float64_multiarray(positions)
        self.send(msg, positions)
        return True

    def trajectory(self, points: np.ndarray, observed_at: float) -> bool:
        """A (T, D) chunk as one JointTrajectory, cut to max_chunk_age_ms and guarded point by point."""
        times = self.period_s * np.arange(1, len(points) + 1)  # what chunk_to_joint_trajectory stamps
        if self.chunk_age_s and len(points) > 1:
            age = self._now() - observed_at
            keep = max(1, int(np.count_nonzero(age + times <= self.chunk_age_s)))
            if keep < len(points):
                self._stats.chunk_actions_expired += len(points) - keep
                points, times = points[:keep], times[:keep]
        command = self.limiter.trajectory(points, times, time.monotonic(), self._measured())
        if not self._guarded(command):
            return False
        msg = rosio.chunk_to_joint_trajectory(command.positions, self.joint_names, self.period_s)
        self.send(msg, command.positions[0])
        return True

    def _guarded(self, command: Limited | None) -> bool:
        """Count what the motion guard did to a command; False when it refused to send any."""
        stats = self._stats
        if command is None:
            stats.no_reference += 1
            reason = f"no measured joint position on {self._reference_topic} to limit the first step from"
            stats.skip(reason)
            self._on_refused(reason)
            return False
        stats.step_limited += command.limited
        stats.position_clipped += command.clipped
        stats.max_step = max(stats.max_step, command.max_step)
        return True

    def send(self, msg: Any, first_action: np.ndarray) -> None:
        if self.publisher is None:
            if self._throttle("would-publish") is not None:
                log.info(
                    "would publish %s on %s (enable_control=false): %s",
                    self.output_type,
                    self.output_topic,
                    np.array2string(np.asarray(first_action), precision=3),
                )
            return
        self.publisher.publish(msg)
        self._stats.actions_published += 1
