"""Deploy videos that show the policy and a summary that says how the task went: sim_front.mp4
starts at the robot's first command (a model that loads for half a minute no longer fills it with
an idle arm) and runs to the end; the summary has the goal distance, and the episodes the sim judged
on robot.sim.episode_topic. A real sim robot on a real rclpy graph, and real infer.py runs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.ros.conftest import wait_until

pytest.importorskip("rclpy")
pytest.importorskip("mujoco")
av = pytest.importorskip("av")

from joshua.config.compose import compose_system_config  # noqa: E402
from joshua.ros import io as rosio  # noqa: E402
from joshua.ros import qos as rosqos  # noqa: E402
from joshua.ros.sim_robot import SimRobotNode  # noqa: E402

pytestmark = pytest.mark.ros
REPO = Path(__file__).resolve().parents[2]
FPS = 10


def frames_in(path: Path) -> int:
    with av.open(str(path)) as container:
        return sum(1 for _ in container.decode(video=0))


@pytest.mark.slow
def test_video_starts_at_the_first_command_and_goal_distance_is_sampled(graph, tmp_path):
    from std_msgs.msg import Float64MultiArray

    config = compose_system_config("infer")
    for cam in config.robot.cameras:
        cam.width, cam.height, cam.fps = 48, 32, FPS
    video = tmp_path / "sim_front.mp4"
    sim = SimRobotNode(config, context=graph.context, node_name="newcomer_sim", video_path=video,
                       video_seconds=0, video_from_first_command=True)
    graph.add(sim)
    probe = graph.node("newcomer_probe")
    commands = probe.create_publisher(Float64MultiArray, config.robot.command_topic, rosqos.command_qos())
    try:
        assert wait_until(lambda: sim.frames_published > 0 and commands.get_subscription_count() >= 1, 20)
        # the "model loading": the arm idles (≥ 3 s), the video must not show it
        idle_since = time.monotonic()
        assert wait_until(lambda: sim.frames_published >= (2 * FPS + 1) * len(config.robot.cameras), 20)
        time.sleep(max(0.0, 3.0 - (time.monotonic() - idle_since)))
        idle_front_frames = sim.frames_published // len(config.robot.cameras)
        target = sim.positions()
        target[0] += 0.4
        started = time.monotonic()
        while time.monotonic() - started < 2.0:
            commands.publish(rosio.array_to_float64_multiarray(target))
            time.sleep(0.05)
    finally:
        graph.remove(probe)
        graph.remove(sim)  # stops the thread: the video is closed
    written = frames_in(video)
    assert idle_front_frames >= 2 * FPS  # the idle part was rendered ...
    # ... but only its last second (the pre-roll) is in the video, then the 2 s of commands
    assert 2 * FPS * 0.6 <= written <= (2 + 1) * FPS * 1.5 + 2
    metrics = sim.task_metrics()
    assert metrics["first_command_s"] is not None and metrics["first_command_s"] >= 2.5
    acting = [d for t, d in metrics["goal_distance"] if t >= metrics["first_command_s"]]
    assert len(acting) >= 3 and all(0 < d < 2 for d in acting)  # end effector ↔ target marker, metres


def test_video_of_a_run_without_commands_keeps_the_last_frames(graph, tmp_path):
    config = compose_system_config("infer")
    for cam in config.robot.cameras:
        cam.width, cam.height, cam.fps = 48, 32, FPS
    video = tmp_path / "idle.mp4"
    sim = SimRobotNode(config, context=graph.context, node_name="newcomer_idle_sim", video_path=video,
                       video_seconds=0, video_from_first_command=True)
    graph.add(sim)
    try:
        assert wait_until(lambda: sim.frames_published >= 3 * FPS * len(config.robot.cameras), 30)
    finally:
        graph.remove(sim)
    assert 1 <= frames_in(video) <= FPS + 1  # the one-second pre-roll, not the idle seconds


def _infer(tmp_path: Path, *overrides: str) -> dict:
    env = {**os.environ, "MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "egl"}
    run_dir = tmp_path / "run"
    done = subprocess.run([sys.executable, str(REPO / "infer.py"), f"hydra.run.dir={run_dir}", *overrides],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "from the first command" in done.stderr
    assert frames_in(run_dir / "sim_front.mp4") > 0
    return json.loads((run_dir / "summary.json").read_text())


@pytest.mark.slow
def test_deploy_summary_has_the_goal_distance(tmp_path):
    summary = _infer(tmp_path, "run.duration_s=3")
    for key in ("goal_distance_start_m", "goal_distance_end_m", "goal_distance_min_m"):
        assert 0 < summary[key] < 2
    assert summary["goal_distance_min_m"] <= min(summary["goal_distance_start_m"], summary["goal_distance_end_m"])


@pytest.mark.slow
def test_deploy_summary_counts_the_episodes_the_sim_judged(tmp_path):
    summary = _infer(tmp_path, "robot=sim_arm_pick_place", "robot.sim.episode_s=1.5", "run.duration_s=5")
    assert summary["episodes_ended"] >= 1 and summary["episodes_success"] == 0  # random noise places nothing
    assert "goal_distance_end_m" in summary  # the box to its goal


def test_a_verdict_published_before_the_watch_matched_still_counts(graph):
    """The episode topic is latched: a subscriber that matches after the verdict (discovery
    takes a moment on a loaded machine) still gets it, so the summary does not miss the episode."""
    from joshua.inference import _EpisodeWatch

    config = compose_system_config("infer", ["robot=sim_arm_pick_place", "robot.sim.episode_s=0.3"])
    for cam in config.robot.cameras:
        cam.width, cam.height, cam.fps = 32, 32, 5
    sim = SimRobotNode(config, context=graph.context, node_name="latched_sim")
    graph.add(sim)
    try:
        assert wait_until(lambda: sim._last_state == (0, "timeout"), 20)  # published, nobody listening
        watch = _EpisodeWatch(graph.node("latched_watch"), config.robot.sim.episode_topic, counting=True)
        assert wait_until(lambda: watch.seen.get(0, {}).get("state") == "timeout", 10)
        assert watch.seen[0]["success"] is False
    finally:
        graph.remove(sim)
