"""backend=lerobot end to end on the CPU, offline: a LeRobot v3 dataset recorded here with our writer,
the tiny SmolVLA (joshua.tools.tiny_smolvla) fine-tuned on it through train.py's config path, MLflow
(sqlite) holding the run, resume, the checkpoint driving the sim robot through the ROS 2 node, and
the errors a wrong dataset or a mismatched checkpoint give."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from joshua.config import ConfigError
from joshua.config.compose import compose_system_config
from joshua.data.episodes import CameraSpec, DatasetSchema, Frame
from joshua.data.writers import make_writer
from joshua.proto import joshua_pb2
from joshua.tools.tiny_smolvla import make_checkpoint
from joshua.train.trainer import run_training
from tests.conftest import REPO_ROOT

pytestmark = pytest.mark.usefixtures("no_network")  # tests/conftest.py: any hub access fails the test
CAMERAS = ("front", "wrist")  # the sim arm's cameras, so the fine-tuned policy runs on it unchanged
JOINTS = 7
TASK = "reach the target"


def record_dataset(root: Path, episodes: int = 3, length: int = 20, joints: int = JOINTS) -> Path:
    """A LeRobot v3 dataset written by our LeRobot writer (what record.py uses): 32×32 video from two
    cameras whose brightness tracks the phase of a smooth joint trajectory, and the next state as action."""
    spec = DatasetSchema(
        fps=10.0,
        cameras=tuple(CameraSpec(cam, 32, 32) for cam in CAMERAS),
        state_names=tuple(f"j{i}" for i in range(joints)),
        action_names=tuple(f"j{i}" for i in range(joints)),
        robot_type="sim_arm",
    )
    writer = make_writer(root, spec, joshua_pb2.DataStoreConfig(format=joshua_pb2.DataStoreConfig.LEROBOT))
    writer.open()
    for ep in range(episodes):
        writer.begin_episode()
        for i in range(length):
            phase = (i / length) * 2 * np.pi
            state = (0.5 * np.sin(np.arange(joints) + phase + ep)).astype(np.float32)
            action = (0.5 * np.sin(np.arange(joints) + phase + ep + 0.3)).astype(np.float32)
            level = int(40 + 150 * (i / length))
            image = np.full((32, 32, 3), level, np.uint8)
            writer.add_frame(Frame(images={"front": image, "wrist": 255 - image}, state=state, action=action,
                                   task=TASK, stamp=i / 10))
        writer.end_episode()
    writer.close()
    return root


def tiny_checkpoint(root: Path, cameras=CAMERAS, state_dim: int = JOINTS) -> Path:
    return make_checkpoint(root, "tiny", cameras, state_dim=state_dim, action_dim=JOINTS, image_hw=(32, 32),
                           chunk_size=10, n_action_steps=10)


def finetune_overrides(dataset: Path, checkpoint: Path, out: Path, steps: int = 20, **extra: str) -> list[str]:
    settings = {
        "steps": steps, "batch_size": 8, "num_workers": 0, "log_interval": 5, "eval_interval": 10,
        "save_interval": 10, "device": "cpu", "learning_rate": 1e-3, **extra,
    }
    return [
        "backend=lerobot",
        "policy=smolvla",
        f"dataset.root={dataset}",
        f"policy.path={checkpoint}",
        "dataset.val_episodes=[2]",
        f"ai.training.output_dir={out}",
        *(f"ai.training.lerobot.{k}={v}" for k, v in settings.items()),
    ]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return record_dataset(tmp_path_factory.mktemp("lerobot_data") / "reach")


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    return tiny_checkpoint(tmp_path_factory.mktemp("tiny_smolvla"))


@pytest.fixture(scope="module")
def finetune(dataset, checkpoint, tmp_path_factory):
    """One tracked 20-step fine-tune (validation and a checkpoint every 10 steps) into a sqlite store."""
    work = tmp_path_factory.mktemp("finetune")
    uri = f"sqlite:///{work / 'mlflow.db'}"
    config = compose_system_config("train", [
        *finetune_overrides(dataset, checkpoint, work / "run"),
        f"tracking.uri={uri}", "tracking.experiment=lerobot_test",
    ])
    return run_training(config), uri


def test_finetune_lowers_the_training_loss_and_validates(finetune):
    result, _ = finetune
    losses = [h["loss"] for h in result.history if "loss" in h]
    assert len(losses) == 4 and all(np.isfinite(losses))
    assert losses[-1] < 0.7 * losses[0], f"training loss did not fall: {losses}"
    validated = [h for h in result.history if "val/loss" in h]
    assert [h["step"] for h in validated] == [10.0, 20.0]
    assert all(h["val/action_mse"] > 0 for h in validated)
    assert result.objective == pytest.approx(-validated[-1]["val/loss"])
    assert result.env_steps == 20 and result.sps > 0


def test_checkpoints_are_laid_out_as_lerobot_train_writes_them(finetune):
    result, _ = finetune
    run = Path(result.run_dir)
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["000010", "000020", "last"]
    last = run / "checkpoints" / "last"
    assert last.resolve().name == "000020" and Path(result.checkpoint) == run / "checkpoints/000020/pretrained_model"
    files = {p.name for p in (last / "pretrained_model").iterdir()}
    assert {"config.json", "model.safetensors", "train_config.json", "policy_preprocessor.json",
            "policy_postprocessor.json"} <= files
    assert json.loads((last / "training_state" / "training_step.json").read_text())["step"] == 20
    from lerobot.configs.train import TrainPipelineConfig

    train_config = TrainPipelineConfig.from_pretrained(last / "pretrained_model")
    assert train_config.policy.type == "smolvla" and train_config.dataset.episodes == [0, 1]


def test_mlflow_holds_the_run_its_metrics_dataset_identity_and_checkpoint(finetune, dataset):
    from mlflow import MlflowClient

    result, uri = finetune
    client = MlflowClient(tracking_uri=uri)
    (run,) = client.search_runs([client.get_experiment_by_name("lerobot_test").experiment_id])
    assert run.info.status == "FINISHED"
    params = run.data.params
    assert params["dataset.root"] == str(dataset.resolve())
    assert params["dataset.info_sha256"] == hashlib.sha256((dataset / "meta/info.json").read_bytes()).hexdigest()
    assert (params["dataset.episodes"], params["dataset.frames"], params["dataset.fps"]) == ("3", "60", "10")
    assert (params["dataset.train_episodes"], params["dataset.val_episodes"]) == ("0,1", "2")
    assert params["policy.type"] == "smolvla" and params["ai.training.backend"] == "lerobot"
    assert run.data.tags["backend"] == "lerobot" and run.data.tags["device"] == "cpu"
    for key in ("loss", "learning_rate", "grad_norm", "samples_per_s"):
        history = client.get_metric_history(run.info.run_id, key)
        assert [m.step for m in history] == [5, 10, 15, 20], key
    assert [m.step for m in client.get_metric_history(run.info.run_id, "val/action_mse")] == [10, 20]
    assert run.data.metrics["final/objective"] == pytest.approx(result.objective)
    artifacts = [a.path for a in client.list_artifacts(run.info.run_id, "checkpoints/000020/pretrained_model")]
    assert "checkpoints/000020/pretrained_model/model.safetensors" in artifacts


def test_resume_continues_from_the_checkpoint_step_exactly(finetune, dataset, checkpoint, tmp_path):
    """From step 10 of the tracked run: the same losses at steps 15 and 20 (weights, optimizer,
    scheduler, RNG and the sampler's place in its epoch all restored)."""
    result, _ = finetune
    config = compose_system_config("train", [
        *finetune_overrides(dataset, checkpoint, tmp_path / "resumed"),
        f"resume={Path(result.run_dir) / 'checkpoints' / '000010'}", "tracking=none",
    ])
    resumed = run_training(config)
    first = {h["step"]: h["loss"] for h in result.history if "loss" in h}
    again = {h["step"]: h["loss"] for h in resumed.history if "loss" in h}
    assert sorted(again) == [15.0, 20.0]
    assert again[15.0] == pytest.approx(first[15.0], rel=1e-5)
    assert again[20.0] == pytest.approx(first[20.0], rel=1e-5)
    assert json.loads((tmp_path / "resumed/checkpoints/last/training_state/training_step.json").read_text())["step"] == 20


def observation(seed: int = 0):
    """What the sim arm's node hands a model: 128×128 camera images, 7 joint positions, the task."""
    from joshua.models import Observation

    rng = np.random.default_rng(seed)
    return Observation(
        images={cam: rng.integers(0, 256, (128, 128, 3), dtype=np.uint8) for cam in CAMERAS},
        joint_names=[f"j{i}" for i in range(JOINTS)], joint_positions=rng.uniform(-0.5, 0.5, JOINTS), task=TASK,
    )


def test_the_output_loads_as_smol_vla_and_produces_actions(finetune):
    from joshua.models import ModelConfig, ModelType, build_model

    result, _ = finetune
    model = build_model(ModelConfig(type=ModelType.SMOL_VLA, checkpoint=result.run_dir, device="cpu",
                                    action_dim=JOINTS, seed=0))
    assert model.image_keys == ["observation.images.front", "observation.images.wrist"]
    out = model.forward(observation())
    assert out["action_chunk"].shape == (10, JOINTS) and np.all(np.isfinite(out["action_chunk"]))


@pytest.mark.ros
def test_the_output_drives_the_sim_robot_through_the_ros_node(finetune):
    pytest.importorskip("rclpy")
    from joshua.inference import run_node

    result, _ = finetune
    config = compose_system_config("infer", [
        "model=smolvla", f"ai.model.checkpoint={result.run_dir}",
        "ai.model.smolvla.camera_map={front: front, wrist: wrist}",
        "run.with_sim=true", "run.max_cycles=3", "ai.model.enable_control=true",
        f"+ai.data_store.metadata.task={TASK}",
    ])
    stats = run_node(config)
    assert stats.cycles == 3 and stats.model_errors == 0 and stats.skipped == 0
    assert stats.actions_published == 3 * 10, "each 10-action chunk is queued and drained at the control rate"


# ---------------------------------------------------------------------------------------- errors
def run_quick(overrides: list[str]):
    return run_training(compose_system_config("train", [*overrides, "tracking=none"]))


def test_missing_dataset_is_a_clear_error(checkpoint, tmp_path):
    with pytest.raises(FileNotFoundError, match=r"dataset\.root .*no such folder.*record\.py"):
        run_quick(finetune_overrides(tmp_path / "nowhere", checkpoint, tmp_path / "out"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match=r"is not a LeRobot dataset: .*meta/info\.json is missing"):
        run_quick(finetune_overrides(tmp_path / "empty", checkpoint, tmp_path / "out"))
    with pytest.raises(ConfigError, match=r"ai\.training\.lerobot\.dataset\.root is required"):
        compose_system_config("train", ["backend=lerobot", "tracking=none"])


def test_a_dataset_that_is_not_v3_is_a_clear_error(dataset, checkpoint, tmp_path):
    old = tmp_path / "old"
    shutil.copytree(dataset, old)
    info = json.loads((old / "meta/info.json").read_text())
    (old / "meta/info.json").write_text(json.dumps({**info, "codebase_version": "v2.1"}))
    with pytest.raises(ValueError, match=r"is a LeRobot v2\.1 dataset; this backend reads v3\.0.*convert"):
        run_quick(finetune_overrides(old, checkpoint, tmp_path / "out"))


def test_camera_mismatch_names_both_sides(dataset, tmp_path):
    other = tiny_checkpoint(tmp_path / "ckpt", cameras=("camera1", "camera2"))
    with pytest.raises(ValueError) as err:
        run_quick(finetune_overrides(dataset, other, tmp_path / "out"))
    text = str(err.value)
    assert f"dataset {dataset.resolve()} and policy {other}" in text
    assert "['observation.images.camera1', 'observation.images.camera2']" in text  # the policy's side
    assert "['observation.images.front', 'observation.images.wrist']" in text  # the dataset's side
    assert "rename_map" in text


def test_rename_map_fits_a_checkpoint_with_other_camera_names(dataset, tmp_path):
    other = tiny_checkpoint(tmp_path / "ckpt", cameras=("camera1", "camera2"))
    result = run_quick([
        *finetune_overrides(dataset, other, tmp_path / "out", steps=2, log_interval=1, eval_interval=2),
        "+ai.training.lerobot.rename_map={observation.images.front: observation.images.camera1, "
        "observation.images.wrist: observation.images.camera2}",
    ])
    assert [h["step"] for h in result.history] == [1.0, 2.0] and np.isfinite(result.history[-1]["val/loss"])


def test_state_dim_mismatch_names_both_sides(dataset, tmp_path):
    other = tiny_checkpoint(tmp_path / "ckpt", state_dim=6)
    with pytest.raises(ValueError, match=r"observation\.state: the policy takes shape \(6,\), the dataset has \(7,\)"):
        run_quick(finetune_overrides(dataset, other, tmp_path / "out"))


def test_config_errors_name_the_field(dataset, checkpoint, tmp_path):
    base = finetune_overrides(dataset, checkpoint, tmp_path / "out")
    with pytest.raises(ConfigError, match=r"episodes \[2\] are in both episodes and val_episodes"):
        compose_system_config("train", [*base, "dataset.episodes=[1,2]", "tracking=none"])
    with pytest.raises(ConfigError, match=r"val_episodes: episodes \[7\] do not exist; the dataset has episodes 0\.\.2"):
        run_quick([*base, "dataset.val_episodes=[7]"])
    with pytest.raises(ConfigError, match=r"policy\.type is 'act' but the checkpoint .* is a 'smolvla' policy"):
        run_quick([*base, "policy=act", f"policy.path={checkpoint}"])
    with pytest.raises(ConfigError, match=r"policy\.type 'nope' is not a LeRobot policy type; known: .*smolvla"):
        run_quick([*base, "policy.path=", "policy.type=nope"])


@pytest.mark.slow
def test_act_trains_from_scratch_on_the_same_dataset(dataset, tmp_path):
    """policy=act from scratch (LeRobot's ACT, shrunk; no pretrained ResNet weights to download)."""
    overrides = [
        "backend=lerobot", "policy=act", f"dataset.root={dataset}", f"ai.training.output_dir={tmp_path / 'act'}",
        *(f"ai.training.lerobot.{k}={v}" for k, v in {
            "steps": 12, "batch_size": 8, "num_workers": 0, "log_interval": 4, "save_interval": 12,
            "device": "cpu", "learning_rate": 1e-3}.items()),
        *(f"+policy.overrides.{k}={v}" for k, v in {
            "chunk_size": 10, "n_action_steps": 10, "dim_model": 32, "n_heads": 2, "dim_feedforward": 64,
            "n_encoder_layers": 1, "n_decoder_layers": 1, "latent_dim": 8,
        }.items()),   # conf/policy/act.yaml trains the ResNet from scratch: no ImageNet download offline
    ]
    result = run_quick(overrides)
    losses = [h["loss"] for h in result.history]
    assert losses[-1] < losses[0], losses
    saved = json.loads((Path(result.checkpoint) / "config.json").read_text())
    assert saved["type"] == "act" and saved["chunk_size"] == 10
    from joshua.models import ModelConfig, ModelType, build_model

    model = build_model(ModelConfig(type=ModelType.ACT, checkpoint=result.run_dir, device="cpu", action_dim=JOINTS))
    assert model.forward(observation())["action_chunk"].shape == (10, JOINTS)
    if importlib.util.find_spec("rclpy") is not None:  # and through the node on the sim robot, as infer.py runs it
        from joshua.inference import run_node

        stats = run_node(compose_system_config("infer", [
            "model=act", f"ai.model.checkpoint={result.run_dir}", "run.with_sim=true", "run.max_cycles=3",
            "ai.model.enable_control=true",
        ]))
        assert stats.cycles == 3 and stats.model_errors == 0 and stats.actions_published == 3 * 10


def test_max_seconds_stops_at_a_log_point_with_a_checkpoint_that_resumes(dataset, tmp_path):
    """ai.training.max_seconds (a preemptible GPU slot): the run stops at the first log point past the
    budget, saves a checkpoint there, and resume= continues it to `steps`."""
    run = tmp_path / "act"
    settings = {"steps": 8, "batch_size": 4, "num_workers": 0, "log_interval": 2, "save_interval": 8, "device": "cpu"}
    overrides = [
        "backend=lerobot", "policy=act", f"dataset.root={dataset}", f"ai.training.output_dir={run}",
        *(f"ai.training.lerobot.{k}={v}" for k, v in settings.items()),
        *(f"+policy.overrides.{k}={v}" for k, v in {
            "chunk_size": 4, "n_action_steps": 4, "dim_model": 16, "n_heads": 2, "dim_feedforward": 32,
            "n_encoder_layers": 1, "n_decoder_layers": 1, "latent_dim": 4}.items()),
    ]
    stopped = run_quick([*overrides, "++ai.training.max_seconds=0.001"])
    assert stopped.env_steps == 2 and Path(stopped.checkpoint).parent.name == "000002"
    resumed = run_quick([*overrides, f"resume={run}"])
    assert resumed.env_steps == 8 and [h["step"] for h in resumed.history if "loss" in h][0] == 4
    with pytest.raises(ConfigError, match=r"ai\.training\.lerobot\.steps = 8: the checkpoint .* is already at step 8"):
        run_quick([*overrides, f"resume={run}"])
    with pytest.raises(ConfigError, match=r"ai\.training\.resume .*nowhere.*: no LeRobot checkpoint there"):
        run_quick([*overrides, f"resume={tmp_path / 'nowhere'}"])


@pytest.mark.slow
def test_diffusion_trains_from_scratch_on_the_same_dataset(dataset, tmp_path):
    """policy=diffusion (LeRobot's Diffusion Policy, shrunk; a 2-frame observation history through
    LeRobot's delta timestamps; no pretrained ResNet weights to download)."""
    overrides = [
        "backend=lerobot", "policy=diffusion", f"dataset.root={dataset}", f"ai.training.output_dir={tmp_path / 'dp'}",
        *(f"ai.training.lerobot.{k}={v}" for k, v in {
            "steps": 8, "batch_size": 8, "num_workers": 0, "log_interval": 4, "save_interval": 8,
            "device": "cpu"}.items()),
        *(f"+policy.overrides.{k}={v}" for k, v in {
            "horizon": 8, "n_action_steps": 4, "n_obs_steps": 2, "down_dims": "[16,32]", "crop_shape": "[28,28]",
            "diffusion_step_embed_dim": 16, "num_train_timesteps": 20, "num_inference_steps": 4,
            "spatial_softmax_num_keypoints": 8, "use_group_norm": "true",
        }.items()),
    ]
    result = run_quick(overrides)
    losses = [h["loss"] for h in result.history]
    assert len(losses) == 2 and all(np.isfinite(losses)), losses
    saved = json.loads((Path(result.checkpoint) / "config.json").read_text())
    assert saved["type"] == "diffusion" and saved["n_obs_steps"] == 2 and saved["horizon"] == 8


@pytest.mark.slow
def test_train_py_sweep_is_one_parent_run_with_a_nested_run_per_job(dataset, checkpoint, tmp_path):
    """`python train.py -m ... learning_rate=a,b`: the same Hydra + MLflow sweep machinery as PPO."""
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    overrides = [o for o in finetune_overrides(dataset, checkpoint, tmp_path / "x", steps=4, log_interval=2,
                                               eval_interval=4, save_interval=4)
                 if not o.startswith(("ai.training.output_dir", "ai.training.lerobot.learning_rate"))]
    result = subprocess.run(
        [sys.executable, str(REPO_ROOT / "train.py"), "-m", *overrides,
         "ai.training.lerobot.learning_rate=1e-3,3e-4", f"tracking.uri={uri}", "tracking.experiment=lerobot_sweep",
         f"hydra.sweep.dir={tmp_path / 'multirun'}"],
        cwd=tmp_path, capture_output=True, text=True, timeout=600,
        env={**os.environ, "PYTHONPATH": str(REPO_ROOT), "OMP_NUM_THREADS": "2"},
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-5000:]
    from mlflow import MlflowClient

    client = MlflowClient(tracking_uri=uri)
    runs = client.search_runs([client.get_experiment_by_name("lerobot_sweep").experiment_id])
    parents = [r for r in runs if r.data.tags.get("sweep") == "true"]
    children = [r for r in runs if "mlflow.parentRunId" in r.data.tags]
    assert len(parents) == 1 and len(children) == 2
    assert {r.data.tags["mlflow.parentRunId"] for r in children} == {parents[0].info.run_id}
    assert sorted(r.data.params["ai.training.lerobot.learning_rate"] for r in children) == ["0.0003", "0.001"]
    assert all(r.info.status == "FINISHED" for r in runs)
    assert all("val/loss" in r.data.metrics and "loss" in r.data.metrics for r in children)
    assert all((tmp_path / "multirun" / str(i) / "checkpoints" / "last" / "pretrained_model").is_dir() for i in (0, 1))


@pytest.mark.slow
def test_bench_cpu_mode_runs_the_loop_and_stock(tmp_path):
    from bench.lerobot_finetune import main

    results = main(["--cpu", "--steps", "4", "--log-every", "2", "--out", str(tmp_path / "out"),
                    "--workdir", str(tmp_path / "work")])
    assert results["ours"]["samples_per_s"] > 0 and results["stock"]["samples_per_s"] > 0
    assert results["ours"]["first_loss"] == pytest.approx(results["stock"]["first_loss"], abs=1e-3)
    assert results["loop_s"] > results["record_s"] > 0
    assert "ours / stock samples/s" in (tmp_path / "out" / "lerobot_finetune_bench.md").read_text()
