"""The DDS transport our ROS 2 processes start with: Fast DDS with a larger shared-memory segment.

Camera streams at control rates overflow Fast DDS's default 512 KiB segment whenever a process
stalls, and the samples dropped then include the JointState that triggers a cycle
(docs/bench_ros.md). Every JOSHUA process that creates a ROS context calls `configure()` first;
a profile file the user already set, or another RMW, is left alone.
"""

from __future__ import annotations

import os
from pathlib import Path

PROFILE = Path(__file__).with_name("fastdds_profile.xml")
PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def configure() -> str | None:
    """Point Fast DDS at our profile; returns the profile path in use (None: not Fast DDS).

    Fast DDS reads the variable when the process creates its first participant, so this must run
    before the first `rclpy.init`.
    """
    if os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") != "rmw_fastrtps_cpp":
        return None
    for name in PROFILE_VARIABLES:
        if os.environ.get(name):
            return os.environ[name]
    os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(PROFILE)
    return str(PROFILE)
