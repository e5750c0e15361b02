"""infer.py end to end as a person runs it: the sim robot + the node, the summary, clean signals."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[2]


def infer(*overrides: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1", COLUMNS="120")
    return subprocess.Popen(
        [sys.executable, "infer.py", *overrides],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def test_main_command_drives_the_sim_robot_and_prints_the_summary(tmp_path):
    """`./run.sh` = infer.py's defaults: sim robot + RandomNoise for run.duration_s, then the summary."""
    pytest.importorskip("mujoco")
    proc = infer("run.duration_s=3", f"hydra.run.dir={tmp_path}")
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 0, out
    assert "inference summary" in out
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["model_errors"] == 0 and summary["dropped_nonfinite"] == 0
    assert summary["actions"] >= 60  # ~3 s at 30 Hz (90 on an idle machine), published to the sim robot
    assert summary["actions"] >= 0.9 * summary["cycles"]  # the node waited for the sim before cycling
    sim_log = (tmp_path / "sim_robot.log").read_text()
    assert "commands (0 ignored)" in sim_log and " 0 commands" not in sim_log
    video = tmp_path / "sim_front.mp4"
    assert video.exists() and video.stat().st_size > 1000
    import av

    with av.open(str(video)) as container:
        frames = sum(1 for _ in container.decode(video=0))
    assert frames >= 30


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_the_node_within_a_second(tmp_path, signum):
    proc = infer(
        "run.with_sim=false",
        "run.duration_s=0",
        "ai.model.trigger=ON_MESSAGE",
        f"hydra.run.dir={tmp_path}",
    )
    lines = []
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if "inference node up" in line:
            break
    assert any("inference node up" in line for line in lines), "".join(lines)
    time.sleep(0.5)
    start = time.monotonic()
    proc.send_signal(signum)
    out, _ = proc.communicate(timeout=10)
    elapsed = time.monotonic() - start
    assert proc.returncode == 0, out
    assert "shutting down" in out and "inference summary" in out
    stopped = re.search(r"stopped ([0-9.]+) s after SIG", out)
    assert stopped and float(stopped.group(1)) < 1.0, out  # node, executor, context all down
    assert elapsed < 3.0, f"process took {elapsed:.2f} s to exit"  # + interpreter teardown
    assert (tmp_path / "summary.json").exists()
