"""Real PPO runs on the reach task (CPU, tiny): learning, checkpoints → PPO_POLICY, resume, video."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from joshua.config.compose import compose_system_config
from joshua.config.errors import ConfigError
from joshua.models import Observation, build_model
from joshua.proto import joshua_pb2
from joshua.train import checkpoint as ckpt
from joshua.train.ppo.networks import ActorCritic, Normalizer
from joshua.train.trainer import run_training

pytestmark = pytest.mark.slow
REPO_ROOT = Path(__file__).resolve().parents[2]

# 64 envs × 16 steps per update; 16-step episodes, so every update ends one episode per env.
TINY = ["task=reach", "algo.num_envs=64", "algo.num_steps=16", "algo.num_minibatches=4",
        "algo.update_epochs=4", "algo.learning_rate=1e-3", "ai.training.task.episode_length=16",
        "ai.training.task.physics_substeps=5", "ai.training.log_interval=1", "ai.training.save_interval=10",
        "tracking=none"]


@pytest.fixture(scope="module")
def first_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reach_run")
    config = compose_system_config("train", TINY + [f"algo.total_timesteps={64 * 16 * 30}",
                                                     f"ai.training.output_dir={out}", "algo.eval_envs=8"])
    return run_training(config), out


def test_tiny_reach_run_improves_return(first_run):
    result, out = first_run
    returns = [h["episode_return"] for h in result.history]
    assert len(returns) == 30 and all(h["episodes"] == 64 for h in result.history)
    first, last = np.mean(returns[:3]), np.mean(returns[-3:])
    assert last > first + 0.25 * abs(first), f"return did not improve: {first:.2f} → {last:.2f}"
    assert result.env_steps == 64 * 16 * 30
    # checkpoints every 10 updates and at the end, `latest` → the last one
    names = sorted(p.name for p in (out / "checkpoints").glob("step_*"))
    assert names == [f"step_{64 * 16 * k:012d}" for k in (10, 20, 30)]
    assert ckpt.find_checkpoint(out).name == names[-1]


def test_checkpoint_loads_into_identical_actions(first_run):
    result, out = first_run
    meta = ckpt.load_metadata(out)
    assert meta["task"] == "reach" and meta["env_steps"] == result.env_steps and meta["action_size"] == 7
    state = ckpt.load_state(out)
    net = ActorCritic.from_metadata(7, meta["network"])
    norm = Normalizer(jnp.asarray(state["normalizer"]["mean"]), jnp.asarray(state["normalizer"]["var"]),
                      jnp.asarray(state["normalizer"]["count"]))
    model = build_model(joshua_pb2.ModelConfig(type=joshua_pb2.PPO_POLICY, checkpoint=str(out), action_dim=7))
    assert model.obs_clip == meta["ppo"]["obs_clip"] == norm.clip == 10.0  # deployed as trained
    rng = np.random.default_rng(0)
    for _ in range(3):
        q = np.array(meta["action_center"]) + rng.uniform(-0.3, 0.3, 7)
        obs = Observation(joint_names=list(meta["joint_names"]), joint_positions=q,
                          joint_velocities=rng.normal(0, 0.1, 7),
                          extras={"target_position": rng.uniform([0.3, -0.2, 0.1], [0.5, 0.2, 0.3])})
        x = model.builder(obs)
        mean, _, _ = net.apply(state["params"], norm(jnp.asarray(x, jnp.float32)))
        expected = np.clip(np.asarray(meta["action_center"]) + np.asarray(meta["action_scale"])
                           * np.clip(np.asarray(mean), -1, 1), meta["ctrl_lower"], meta["ctrl_upper"])
        np.testing.assert_allclose(model.forward(obs)["actions"], expected, atol=1e-5)


def test_best_checkpoint_holds_the_highest_evaluation(first_run):
    """checkpoints/best: the state of the update whose deterministic evaluation returned most, kept
    beside `latest` (which resume follows) and deployable as a PPO_POLICY."""
    result, out = first_run
    evals = [(h["eval/episode_return"], h["env_steps"]) for h in result.history]
    best_return, best_steps = max(evals)
    best = out / "checkpoints" / "best"
    assert result.best_checkpoint == str(best)
    meta = json.loads((best / "metadata.json").read_text())
    assert meta["env_steps"] == best_steps and meta["eval"]["eval/episode_return"] == pytest.approx(best_return)
    assert ckpt.best_eval_return(out) == pytest.approx(best_return)
    assert ckpt.find_checkpoint(out).name == f"step_{result.env_steps:012d}"  # latest is not the best
    state = ckpt.load_state(best)
    assert int(state["env_steps"]) == best_steps
    model = build_model(joshua_pb2.ModelConfig(type=joshua_pb2.PPO_POLICY, checkpoint=str(best), action_dim=7))
    assert model.checkpoint_dir == best


def test_reach_policy_drives_the_sim_robot_over_ros(first_run, tmp_path):
    """infer.py model=ppo_policy: the sim robot publishes its (moving) goal marker, the node feeds it
    to the policy as Observation.extras["target_position"] and publishes the policy's commands."""
    pytest.importorskip("rclpy")
    _, out = first_run
    proc = subprocess.run(
        [sys.executable, "infer.py", "model=ppo_policy", f"ai.model.checkpoint={out}", "run.duration_s=4",
         "robot.sim.target_period_s=1", "robot.cameras=[]", f"hydra.run.dir={tmp_path}"],
        cwd=REPO_ROOT, env=dict(os.environ, PYTHONUNBUFFERED="1"), capture_output=True, text=True, timeout=180,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["model_errors"] == 0 and summary["dropped_nonfinite"] == 0, summary
    assert summary["actions"] >= 50 and summary["actions"] >= 0.9 * summary["cycles"], summary  # 25 Hz for 4 s
    sim_log = (tmp_path / "sim_robot.log").read_text()
    assert "goal marker on /target_position, moved every 1 s" in sim_log
    assert "commands (0 ignored)" in sim_log and " 0 commands" not in sim_log


def test_resume_names_a_setting_that_changes_the_saved_layout(first_run, tmp_path):
    _, out = first_run
    config = compose_system_config("train", TINY + [f"ai.training.output_dir={tmp_path}", f"resume={out}",
                                                     "algo.activation=tanh"])
    with pytest.raises(ConfigError, match=r"algo\.activation='relu', this run has 'tanh'"):
        run_training(config)


def test_resume_continues_step_count_and_curve(first_run, tmp_path):
    result, out = first_run
    config = compose_system_config("train", TINY + [f"algo.total_timesteps={64 * 16 * 34}",
                                                     f"ai.training.output_dir={tmp_path}", f"resume={out}",
                                                     "viewer=video"])
    resumed = run_training(config)
    assert resumed.env_steps == 64 * 16 * 34
    assert [h["env_steps"] for h in resumed.history] == [64 * 16 * k for k in range(31, 35)]
    first_returns = [h["episode_return"] for h in result.history]
    # the curve continues where it was, not from the untrained start
    assert np.mean([h["episode_return"] for h in resumed.history]) > np.mean(first_returns[:3]) + 0.5 * (
        np.mean(first_returns[-3:]) - np.mean(first_returns[:3]))
    meta = json.loads((Path(resumed.checkpoint) / "metadata.json").read_text())
    assert meta["update"] == 34
    # optimiser state continued too (Adam's step count)
    state = ckpt.load_state(resumed.checkpoint)
    counts = [v for k, v in jax.tree_util.tree_flatten_with_path(state["opt_state"])[0]
              if "count" in jax.tree_util.keystr(k)]
    assert counts and int(np.asarray(counts[0])) == 34 * 4 * 4
    # viewer=video headless → an mp4 of the final policy
    assert resumed.videos and Path(resumed.videos[0]).stat().st_size > 1000


def test_a_killed_run_resumes_from_its_last_checkpoint(tmp_path):
    """`train.py` killed with SIGKILL (no handler runs) between saves, and once more as if mid-save
    (a half-written `.tmp_*` folder left behind): `resume=` continues from the last complete checkpoint."""
    run_dir, per_update = tmp_path / "killed", 64 * 16
    with open(tmp_path / "train.log", "w") as log_file:   # a file, not a pipe nobody reads
        process = subprocess.Popen(
            [sys.executable, str(REPO_ROOT / "train.py"), *TINY, "ai.training.save_interval=2",
             f"algo.total_timesteps={per_update * 100_000}", f"ai.training.output_dir={run_dir}"],
            cwd=tmp_path, stdout=log_file, stderr=subprocess.STDOUT)
    latest = run_dir / "checkpoints" / "latest"
    deadline = time.monotonic() + 300
    while not (latest.exists() and latest.read_text() >= f"step_{per_update * 4:012d}"):
        assert process.poll() is None and time.monotonic() < deadline, (tmp_path / "train.log").read_text()[-3000:]
        time.sleep(0.2)
    process.kill()
    process.wait(timeout=60)
    saved = ckpt.find_checkpoint(run_dir)
    saved_steps = int(json.loads((saved / "metadata.json").read_text())["env_steps"])
    assert saved_steps % (2 * per_update) == 0 and saved_steps >= 4 * per_update
    half_written = run_dir / "checkpoints" / f".tmp_step_{saved_steps + 2 * per_update:012d}_1"
    half_written.mkdir(exist_ok=True)
    (half_written / "state.msgpack").write_bytes(b"\x85")   # a save cut short
    assert ckpt.find_checkpoint(run_dir) == saved

    resumed = run_training(compose_system_config("train", TINY + [
        f"algo.total_timesteps={saved_steps + 2 * per_update}", f"ai.training.output_dir={tmp_path / 'resumed'}",
        f"resume={run_dir}"]))
    assert [h["env_steps"] for h in resumed.history] == [saved_steps + per_update, saved_steps + 2 * per_update]
    meta = json.loads((Path(resumed.checkpoint) / "metadata.json").read_text())
    assert meta["update"] == saved_steps // per_update + 2
