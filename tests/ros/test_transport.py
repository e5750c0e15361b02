"""The Fast DDS profile our ROS processes start with: set unless the user chose one, and really used."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from joshua.ros import transport

pytestmark = pytest.mark.ros


@pytest.fixture
def clean_env(monkeypatch):
    for name in (*transport.PROFILE_VARIABLES, "RMW_IMPLEMENTATION"):
        monkeypatch.delenv(name, raising=False)
    return monkeypatch


def test_configure_points_fast_dds_at_the_shipped_profile(clean_env):
    assert transport.configure() == str(transport.PROFILE)
    assert os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(transport.PROFILE)
    assert transport.PROFILE.is_file()


def test_a_profile_the_user_set_is_kept(clean_env, tmp_path):
    mine = tmp_path / "site.xml"
    clean_env.setenv("FASTDDS_DEFAULT_PROFILES_FILE", str(mine))
    assert transport.configure() == str(mine)
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in os.environ


def test_another_rmw_is_left_alone(clean_env):
    clean_env.setenv("RMW_IMPLEMENTATION", "rmw_cyclonedds_cpp")
    assert transport.configure() is None
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in os.environ


PROBE = """
import glob, json, os, sys, time
from joshua.ros import transport
transport.configure()
before = set(glob.glob("/dev/shm/fastrtps_*"))
import rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node("transport_probe")
node.create_publisher(String, "/transport_probe", 10)
time.sleep(0.3)
sizes = [os.path.getsize(p) for p in set(glob.glob("/dev/shm/fastrtps_*")) - before]
node.destroy_node()
rclpy.shutdown()
print(json.dumps(sizes))
"""


@pytest.mark.skipif(not Path("/dev/shm").is_dir(), reason="Fast DDS shared memory lives in /dev/shm")
def test_a_ros_process_gets_the_larger_shared_memory_segment(tmp_path):
    pytest.importorskip("rclpy")
    env = {k: v for k, v in os.environ.items() if k not in transport.PROFILE_VARIABLES}
    out, err = tmp_path / "out.txt", tmp_path / "err.txt"
    with out.open("w") as stdout, err.open("w") as stderr:
        code = subprocess.run([sys.executable, "-c", PROBE], env=env, stdout=stdout, stderr=stderr,
                              timeout=60, cwd=Path(__file__).resolve().parents[2]).returncode
    assert code == 0, err.read_text()
    assert "XMLPARSER" not in err.read_text()  # Fast DDS parsed the profile
    sizes = json.loads(out.read_text().strip().splitlines()[-1])
    assert max(sizes) >= 8 * 2**20, sizes  # our 8 MiB segment (Fast DDS's default is 512 KiB)
