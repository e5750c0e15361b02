"""End to end without hardware: `record.py` starts the simulated arm, the scripted teleoperator and
the recorder, and writes a LeRobot dataset that LeRobot loads; SIGKILL of `record.py` at a random
moment loses no completed episode, and the next run continues the numbering."""

from __future__ import annotations

import os
import random
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]

SAVED = re.compile(r"episode (\d+) saved")


def record_cmd(root, run_dir, *overrides):
    return [
        sys.executable,
        "record.py",
        f"ai.data_store.base_path={root}",
        "ai.data_store.repo_id=test/e2e",
        "ai.data_store.video_codec=h264",
        "ai.data_store.episode_time_s=1.5",
        "ai.data_store.reset_time_s=0.2",
        f"hydra.run.dir={run_dir}",
        *overrides,
    ]


def env():
    # a domain of its own: other suites on this machine publish the same topic names (/joint_states, ...)
    domain = str(random.SystemRandom().randint(101, 200))
    return {**os.environ, "COLUMNS": "250", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "ROS_DOMAIN_ID": domain}


def test_record_py_with_the_sim_writes_a_dataset_lerobot_loads(tmp_path, repo_root):
    from lerobot.datasets import LeRobotDataset

    from joshua.config import load_pbtxt

    root = tmp_path / "ds"
    result = subprocess.run(
        record_cmd(root, tmp_path / "run", "ai.data_store.num_episodes=2"),
        cwd=repo_root, capture_output=True, text=True, timeout=180, env=env(),
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    ds = LeRobotDataset("test/e2e", root=root)
    assert ds.num_episodes == 2 and len(ds) >= 30
    config = load_pbtxt(tmp_path / "run" / "system_config.pbtxt")  # the run's source of truth
    lower = np.array([j.lower for j in config.robot.joints])
    upper = np.array([j.upper for j in config.robot.joints])
    item = ds[len(ds) // 2]
    assert item["observation.images.front"].shape == (3, 128, 128)
    assert np.all(item["action"].numpy() >= lower - 1e-5) and np.all(item["action"].numpy() <= upper + 1e-5)
    assert (tmp_path / "run" / "summary.json").is_file()


def test_sigkill_of_record_py_then_restart_continues(tmp_path, repo_root):
    from lerobot.datasets import LeRobotDataset

    root = tmp_path / "ds"
    proc = subprocess.Popen(
        record_cmd(root, tmp_path / "run1", "ai.data_store.num_episodes=0"),
        cwd=repo_root, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env(),
    )
    saved: list[int] = []
    deadline = time.monotonic() + 150
    try:
        for line in proc.stdout:
            match = SAVED.search(line)
            if match:
                saved.append(int(match.group(1)))
                if len(saved) == 2:
                    break
            assert time.monotonic() < deadline, "record.py saved nothing in time"
        time.sleep(random.Random(7).uniform(0.0, 1.5))  # somewhere inside episode 2 (or its save)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=30)
    assert saved == [0, 1]

    result = subprocess.run(
        record_cmd(root, tmp_path / "run2", "ai.data_store.num_episodes=1"),
        cwd=repo_root, capture_output=True, text=True, timeout=180, env=env(),
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    resumed = [int(m) for m in SAVED.findall(result.stdout + result.stderr)]
    assert len(resumed) == 1 and resumed[0] in (2, 3)  # 3 if episode 2 was committed just before the kill
    ds = LeRobotDataset("test/e2e", root=root)
    assert ds.num_episodes == resumed[0] + 1
    _ = ds[len(ds) - 1]["observation.images.wrist"]  # the last episode's video decodes
