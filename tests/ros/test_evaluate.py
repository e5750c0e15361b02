"""The closed loop a manipulation user runs: expert demonstrations recorded through ROS 2, a
policy trained on them, and `eval.py` measuring success through the inference node against the
sim robot's pick_place episodes (reset service, verdict topic), into one MLflow run."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")
pytest.importorskip("mujoco")

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[2]
TASK_TEXT = "pick up the red box and place it at the green marker"
# Policies that cannot place the box (noise, an 8-step ACT) run to the timeout: 2 s episodes
# instead of the task's 6 s exercise the same harness.
SHORT_EPISODES = "robot.sim.episode_s=2"
TINY_ACT = {"chunk_size": 10, "n_action_steps": 10, "dim_model": 32, "n_heads": 2, "dim_feedforward": 64,
            "n_encoder_layers": 1, "n_decoder_layers": 1, "latent_dim": 8}   # seconds to train on a CPU


def run(script: str, *overrides: str, timeout: float = 300) -> str:
    env = dict(os.environ, PYTHONUNBUFFERED="1", COLUMNS="160")
    proc = subprocess.run([sys.executable, script, *overrides], cwd=REPO, env=env, capture_output=True,
                          text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    return proc.stdout + proc.stderr


def mlflow_run(store: Path, experiment: str):
    import mlflow

    client = mlflow.MlflowClient(tracking_uri=f"sqlite:///{store}")
    exp = client.get_experiment_by_name(experiment)
    runs = client.search_runs([exp.experiment_id])
    assert len(runs) == 1
    return client, runs[0]


def check_evaluation(out: Path, store: Path, episodes: int) -> dict:
    summary = json.loads((out / "eval_summary.json").read_text())
    assert summary["episodes"] == episodes and len(summary["per_episode"]) == episodes
    lo, hi = summary["success_ci95"]
    assert 0.0 <= lo <= summary["success_rate"] <= hi <= 1.0
    assert [e["seed"] for e in summary["per_episode"]] == list(range(1, episodes + 1))  # seeded episodes
    assert all(e["state"] in ("success", "timeout") for e in summary["per_episode"])
    assert summary["latency_p50_ms"] is not None and summary["node"]["actions"] > 0
    assert (out / "sim_front.mp4").stat().st_size > 1000            # the first episodes on video
    client, mrun = mlflow_run(store, "eval_pick_place")
    assert mrun.data.metrics["success_rate"] == summary["success_rate"]
    assert mrun.data.params["operation_mode"] == "EVALUATION"       # params: the SystemConfig
    names = {a.path for a in client.list_artifacts(mrun.info.run_id, "evaluation")}
    assert {"evaluation/eval_summary.json", "evaluation/sim_front.mp4"} <= names
    return summary


@pytest.mark.slow
def test_random_noise_is_evaluated_through_the_node(tmp_path):
    out, store = tmp_path / "eval", tmp_path / "mlflow.db"
    run("eval.py", "model=random_noise", "ai.evaluation.episodes=2", "ai.evaluation.videos=1", SHORT_EPISODES,
        f"tracking.uri=sqlite:///{store}", f"hydra.run.dir={out}")
    summary = check_evaluation(out, store, 2)
    assert summary["success_rate"] == 0.0   # noise never places the box


def test_evaluation_needs_sim_episodes(tmp_path):
    proc = subprocess.run([sys.executable, "eval.py", "robot=sim_arm", "tracking=none", f"hydra.run.dir={tmp_path}"],
                          cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "robot.sim.episode_task" in proc.stdout + proc.stderr


@pytest.fixture(scope="module")
def expert_demos(tmp_path_factory) -> Path:
    """Two expert demonstrations recorded exactly as a person's teleop session would be."""
    root = tmp_path_factory.mktemp("demos") / "pick_place"
    run("record.py", "robot=sim_arm_pick_place", "ai.data_store.teleop=expert",
        "ai.data_store.reset_service=/sim/reset_episode", "ai.data_store.episode_info_topic=/sim/episode",
        "ai.data_store.episode_time_s=0", "ai.data_store.num_episodes=2", f"ai.data_store.base_path={root}",
        f"ai.data_store.metadata.task={TASK_TEXT}", f"hydra.run.dir={root.parent / 'run'}")
    return root


@pytest.mark.slow
def test_expert_demos_succeed_and_load_with_stock_lerobot(expert_demos):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from joshua.data.writers import read_episode_meta
    from joshua.proto import joshua_pb2

    ds = LeRobotDataset("local/pick_place", root=expert_demos)
    assert ds.num_episodes == 2 and ds.meta.tasks.index.tolist() == [TASK_TEXT]
    assert {"observation.images.front", "observation.images.wrist", "observation.state", "action"} <= set(ds.features)
    meta = read_episode_meta(expert_demos, joshua_pb2.DataStoreConfig.LEROBOT)
    assert [m["success"] for m in meta] == [True, True]        # the sim's verdict, per episode
    assert all(m["info"]["distance"] < 0.03 for m in meta)
    actions = np.stack([ds[i]["action"].numpy() for i in range(0, ds.num_frames, 10)])
    assert actions[:, 6].min() < 0.01 and actions[:, 6].max() > 0.03   # the gripper opened and closed
    assert_episodes_start_at_home(ds)


def assert_episodes_start_at_home(ds) -> None:
    """Each demonstration starts where the reset put the arm, so it holds the whole approach (a
    policy is evaluated from there), and its first action is a step of the new plan, not the end
    of the last episode's."""
    from joshua.config.compose import compose_system_config

    home = np.array([j.default_position for j in compose_system_config("record").robot.joints])
    starts = ds.meta.episodes["dataset_from_index"]
    for start in starts:
        state, action = ds[int(start)]["observation.state"].numpy(), ds[int(start)]["action"].numpy()
        assert np.abs(state - home).max() < 0.15, (int(start), state)
        assert np.abs(action - state).max() < 0.5, (int(start), action, state)


@pytest.mark.slow
def test_tiny_act_trained_on_the_demos_is_evaluated_through_the_node(expert_demos, tmp_path):
    out_train = tmp_path / "act"
    run("train.py", "backend=lerobot", "policy=act", f"dataset.root={expert_demos}", "tracking=none",
        f"ai.training.output_dir={out_train}", f"hydra.run.dir={out_train}",
        *(f"ai.training.lerobot.{k}={v}" for k, v in {
            "steps": 8, "batch_size": 4, "num_workers": 0, "log_interval": 4, "save_interval": 8,
            "device": "cpu"}.items()),
        *(f"+policy.overrides.{k}={v}" for k, v in {**TINY_ACT, "pretrained_backbone_weights": '"null"'}.items()),
        timeout=600)
    out, store = tmp_path / "eval", tmp_path / "mlflow.db"
    run("eval.py", "model=act", f"ai.model.checkpoint={out_train}", "ai.evaluation.episodes=2",
        "ai.evaluation.videos=1", SHORT_EPISODES, f"tracking.uri=sqlite:///{store}", f"hydra.run.dir={out}")
    check_evaluation(out, store, 2)


@pytest.mark.slow
def test_environment_state_demos_train_an_act_that_the_node_feeds_the_box_and_goal(tmp_path):
    """The world-state path end to end: demos recorded with the box pose and the goal as
    observation.environment_state (no cameras), an ACT trained on them, evaluated through the node,
    which concatenates the same topics in the same order."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tmp_path / "state_demos"
    run("record.py", "experiment=record_pick_place_state", "ai.data_store.num_episodes=2",
        f"ai.data_store.base_path={root}", f"hydra.run.dir={tmp_path / 'rec'}")
    ds = LeRobotDataset("local/state_demos", root=root)
    assert ds.num_episodes == 2 and not ds.meta.camera_keys
    names = ds.meta.features["observation.environment_state"]["names"]
    assert names == ["box_x", "box_y", "box_z", "box_qw", "box_qx", "box_qy", "box_qz", "goal_x", "goal_y", "goal_z"]
    first, last = ds[0]["observation.environment_state"].numpy(), ds[ds.num_frames - 1]["observation.environment_state"].numpy()
    assert abs(np.linalg.norm(first[3:7]) - 1.0) < 1e-3                  # a unit quaternion: the box pose
    assert np.linalg.norm(last[:3] - last[7:]) < 0.03                     # the expert placed it: box at the goal
    assert np.linalg.norm(first[:3] - first[7:]) > 0.03                   # ... which it did not start at
    assert_episodes_start_at_home(ds)

    out_train = tmp_path / "act"
    run("train.py", "backend=lerobot", "policy=act", f"dataset.root={root}", "tracking=none",
        f"ai.training.output_dir={out_train}", f"hydra.run.dir={out_train}",
        *(f"ai.training.lerobot.{k}={v}" for k, v in {
            "steps": 8, "batch_size": 4, "num_workers": 0, "log_interval": 4, "save_interval": 8,
            "device": "cpu"}.items()),
        *(f"+policy.overrides.{k}={v}" for k, v in TINY_ACT.items()), timeout=600)
    out, store = tmp_path / "eval", tmp_path / "mlflow.db"
    run("eval.py", "model=act_state", f"ai.model.checkpoint={out_train}", "ai.evaluation.episodes=2",
        "ai.evaluation.videos=1", SHORT_EPISODES, f"tracking.uri=sqlite:///{store}", f"hydra.run.dir={out}")
    check_evaluation(out, store, 2)


def test_end_effector_teleop_moves_the_gripper_the_commanded_step():
    import rclpy

    from joshua.config.compose import compose_system_config
    from joshua.ros.teleop import EndEffectorTeleop

    config = compose_system_config("record", ["robot=sim_arm_pick_place"])
    rclpy.init()
    teleop = EndEffectorTeleop(config, rate_hz=10.0, step_m=0.01)
    try:
        start = teleop.ee.copy()
        for key in "wwaar":   # +2 cm x, +2 cm y, +1 cm z
            assert teleop.handle_key(key)
        pos, rot = teleop.ik.site_pose(teleop.target(0.0)[:6])
        np.testing.assert_allclose(pos - start, [0.02, 0.02, 0.01], atol=1e-3)
        np.testing.assert_allclose(rot[:, 2], [0, 0, -1], atol=0.02)          # fingers still point down
        assert teleop.handle_key("g") and teleop.target(0.0)[6] == teleop.lower[6]
        before = teleop.target(0.0)
        for _ in range(80):   # far out of reach: the joints stay in their limits, no jump per key
            teleop.handle_key("w")
            q = teleop.target(0.0)
            assert np.all(q >= teleop.lower) and np.all(q <= teleop.upper)
            assert np.abs(q - before).max() <= teleop.max_joint_step + 1e-9
            before = q
        assert not teleop.handle_key("x")
    finally:
        teleop.node.destroy_node()
        rclpy.shutdown()


@pytest.mark.slow
def test_the_shipped_pick_place_policy_succeeds_through_the_node(tmp_path):
    """The MJX-trained policy (docs/results/pick_place_policy) deployed as PPO_POLICY: box pose and
    goal as observation extras, arm commands relative to the measured joints, through the guard."""
    out = tmp_path / "eval"
    run("eval.py", "model=ppo_pick_place", "ai.model.checkpoint=docs/results/pick_place_policy",
        "ai.evaluation.episodes=3", "ai.evaluation.videos=0", "tracking=none", f"hydra.run.dir={out}")
    summary = json.loads((out / "eval_summary.json").read_text())
    assert summary["successes"] >= 2, summary["per_episode"]   # 98 % over 100 episodes (docs/pick_place.md)
    assert summary["node"]["model_errors"] == 0 and summary["node"]["bad_outputs"] == 0
