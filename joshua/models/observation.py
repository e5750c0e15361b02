"""The model-side view of one control cycle's inputs: plain numpy, no ROS types.

`joshua.ros.io` builds an Observation from ROS messages; synthetic drivers (dry runs, tests, benches)
build one directly. Models never see a ROS message, so they import no rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Observation:
    """Latest inputs per topic, with their stamps (seconds, ROS time of the message header)."""

    images: dict[str, np.ndarray] = field(default_factory=dict)  # camera name → HxWxC uint8 (or HxW depth)
    joint_names: list[str] = field(default_factory=list)
    joint_positions: np.ndarray = field(default_factory=lambda: np.zeros(0))
    joint_velocities: np.ndarray = field(default_factory=lambda: np.zeros(0))
    joint_efforts: np.ndarray = field(default_factory=lambda: np.zeros(0))
    task: str = ""
    stamps: dict[str, float] = field(default_factory=dict)  # topic → stamp of the message used
    # Optional extra state for simulated/learned policies (e.g. a target position), by name.
    extras: dict[str, np.ndarray] = field(default_factory=dict)

    def oldest_stamp(self) -> float | None:
        return min(self.stamps.values()) if self.stamps else None
