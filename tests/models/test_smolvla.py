"""SmolVLA behind ModelBase, offline: a tiny random-weight checkpoint saved as lerobot-train saves it.

Everything here runs real LeRobot and transformers classes on the CPU with HF_HUB_OFFLINE=1 and a
socket guard that fails any test that tries to reach the network.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from joshua.config import ConfigError, finalize, load_pbtxt
from joshua.config.compose import compose_system_config
from joshua.inference import run_dry
from joshua.models import ModelConfig, ModelRegistry, ModelType, Observation, SmolVLAModel, build_model
from joshua.tools.tiny_smolvla import make_checkpoint

pytestmark = pytest.mark.usefixtures("no_network")  # tests/conftest.py: any hub access fails the test
CAMERAS = ("camera1", "camera2")


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return make_checkpoint(tmp_path_factory.mktemp("smolvla"), "tiny", CAMERAS, state_dim=7, action_dim=7)


def model_config(checkpoint, **smolvla) -> ModelConfig:
    config = ModelConfig(
        type=ModelType.SMOL_VLA, checkpoint=str(checkpoint), device="cpu", action_dim=7, seed=3
    )
    for key, value in smolvla.items():
        if key == "camera_map":
            config.smolvla.camera_map.update(value)
        else:
            setattr(config.smolvla, key, value)
    return config


def observation(
    seed: int = 0, task: str = "pick up the red cube", cameras=CAMERAS, joints: int = 7
) -> Observation:
    rng = np.random.default_rng(seed)
    return Observation(
        images={cam: rng.integers(0, 256, size=(96, 128, 3), dtype=np.uint8) for cam in cameras},
        joint_names=[f"j{i}" for i in range(joints)],
        joint_positions=rng.uniform(-1, 1, joints),
        task=task,
    )


@pytest.fixture(scope="module")
def model(checkpoint):
    return build_model(model_config(checkpoint))


def test_checkpoint_is_laid_out_like_lerobot_train(checkpoint):
    names = {p.name for p in checkpoint.iterdir()}
    assert {"config.json", "model.safetensors", "train_config.json"} <= names
    assert {"policy_preprocessor.json", "policy_postprocessor.json"} <= names
    assert any(
        n.startswith("policy_preprocessor_step_") and n.endswith("normalizer_processor.safetensors")
        for n in names
    )
    backbone = checkpoint.parent / "backbone"
    assert {"config.json", "tokenizer.json", "tokenizer_config.json", "preprocessor_config.json"} <= {
        p.name for p in backbone.iterdir()
    }
    config = json.loads((checkpoint / "config.json").read_text())
    assert config["type"] == "smolvla" and config["vlm_model_name"] == str(backbone)
    assert set(config["input_features"]) == {
        "observation.images.camera1",
        "observation.images.camera2",
        "observation.state",
    }


def test_registered_and_importing_models_stays_cheap():
    assert ModelRegistry.instance().get_class(ModelType.SMOL_VLA) is SmolVLAModel
    code = "import sys, joshua.models; print(sorted(m for m in ('torch', 'lerobot', 'transformers') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_forward_returns_next_action_and_chunk(model):
    out = model.forward(observation())
    chunk = out["action_chunk"]
    assert chunk.shape == (50, 7) and chunk.dtype == np.float64 and np.all(np.isfinite(chunk))
    np.testing.assert_array_equal(out["actions"], chunk[0])
    assert np.ptp(chunk, axis=0).max() > 1e-3, "a random policy still moves along its chunk"


def test_forward_matches_stock_lerobot_inference_with_same_noise(checkpoint, model):
    """Our sampler vs SmolVLAPolicy.predict_action_chunk through LeRobot's own processors."""
    import torch
    from lerobot.policies import make_pre_post_processors
    from lerobot.policies.smolvla import SmolVLAPolicy
    from lerobot.policies.utils import prepare_observation_for_inference

    policy = SmolVLAPolicy.from_pretrained(checkpoint).eval()
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(checkpoint))
    obs = observation(seed=5, task="open the drawer")
    raw = {f"observation.images.{c}": img for c, img in obs.images.items()}
    raw["observation.state"] = obs.joint_positions.astype(np.float32)
    batch = pre(prepare_observation_for_inference(raw, torch.device("cpu"), obs.task, ""))
    noise = torch.randn(1, 50, 32, generator=torch.Generator().manual_seed(11))
    stock = post(policy.predict_action_chunk(batch, noise=noise.clone()))[0].numpy()

    processed = model.preprocess_input(model.handle_input(obs))
    processed["noise"] = noise.clone()
    ours = model.postprocess_output(model.inference(processed))["action_chunk"]
    np.testing.assert_allclose(ours, stock, atol=2e-5, rtol=1e-5)


def test_stock_sampler_option_agrees_with_fast_and_seed_reproduces(checkpoint, model):
    stock = build_model(model_config(checkpoint, sampler="stock"))
    fast = build_model(model_config(checkpoint))
    obs = observation(seed=2)
    np.testing.assert_allclose(
        fast.forward(obs)["action_chunk"], stock.forward(obs)["action_chunk"], atol=2e-5
    )
    again = build_model(model_config(checkpoint))
    np.testing.assert_array_equal(
        again.forward(obs)["action_chunk"], build_model(model_config(checkpoint)).forward(obs)["action_chunk"]
    )


def test_actions_depend_on_images_state_and_task(model, checkpoint):
    fresh = lambda: build_model(model_config(checkpoint))  # noqa: E731  same seed → same noise each time
    base = fresh().forward(observation(seed=0))["action_chunk"]
    other_task = fresh().forward(observation(seed=0, task="push the blue block left"))["action_chunk"]
    obs = observation(seed=0)
    obs.images["camera1"] = 255 - obs.images["camera1"]
    other_image = fresh().forward(obs)["action_chunk"]
    obs = observation(seed=0)
    obs.joint_positions = obs.joint_positions + 0.5
    other_state = fresh().forward(obs)["action_chunk"]
    for other in (other_task, other_image, other_state):
        assert np.abs(other - base).max() > 1e-4


def test_clips_to_joint_limits_and_accepts_rgba_and_grey(model):
    model.set_joint_limits(np.full(7, -0.01), np.full(7, 0.01))
    try:
        obs = observation(seed=1)
        obs.images["camera1"] = np.concatenate(
            [obs.images["camera1"], np.full((96, 128, 1), 255, np.uint8)], axis=2
        )
        obs.images["camera2"] = obs.images["camera2"][:, :, 0]
        out = model.forward(obs)
        assert np.all(np.abs(out["action_chunk"]) <= 0.01) and np.all(np.abs(out["actions"]) <= 0.01)
    finally:
        model.joint_lower = model.joint_upper = None


def test_camera_map_routes_robot_cameras(checkpoint):
    mapped = build_model(
        model_config(checkpoint, camera_map={"front": "camera1", "wrist": "observation.images.camera2"})
    )
    plain = build_model(model_config(checkpoint))
    obs = observation(seed=4)
    renamed = observation(seed=4, cameras=("front", "wrist"))
    np.testing.assert_array_equal(mapped.forward(renamed)["action_chunk"], plain.forward(obs)["action_chunk"])


def test_clear_errors(checkpoint, model, tmp_path):
    with pytest.raises(FileNotFoundError, match=r"not found; looked in: .*nowhere.*tiny_smolvla"):
        build_model(model_config(tmp_path / "nowhere"))
    with pytest.raises(FileNotFoundError, match=r"HF cache .*someone/not_cached"):
        build_model(model_config("someone/not_cached"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="no config.json"):
        build_model(model_config(tmp_path / "empty"))
    with pytest.raises(
        ValueError, match=r"expects cameras \['camera1', 'camera2'\].*has \['front', 'wrist'\].*camera_map"
    ):
        model.forward(observation(cameras=("front", "wrist")))
    with pytest.raises(
        ValueError,
        match=r"camera_map .*unknown: \['observation.images.top'\], unmapped: \['observation.images.camera2'\]",
    ):
        build_model(model_config(checkpoint, camera_map={"front": "camera1", "wrist": "top"}))
    with pytest.raises(ValueError, match=r"7-dim observation.state; the observation has 6 joint positions"):
        model.forward(observation(joints=6))
    config = model_config(checkpoint)
    config.action_dim = 6
    with pytest.raises(ValueError, match=r"action_dim = 6 but the checkpoint .* predicts 7-dim actions"):
        build_model(config)
    with pytest.raises(ValueError, match=r"sampler 'slow' is not known; allowed: fast, stock"):
        build_model(model_config(checkpoint, sampler="slow"))
    with pytest.raises(ValueError, match=r"dtype 'int8' is not supported"):
        build_model(model_config(checkpoint, dtype="int8"))


def test_moved_checkpoint_finds_its_backbone(tmp_path):
    original = make_checkpoint(tmp_path / "first", "tiny", CAMERAS)
    shutil.move(original.parent, tmp_path / "moved")
    moved = build_model(model_config(tmp_path / "moved"))  # a run folder: <root>/pretrained_model is found
    assert moved.forward(observation())["action_chunk"].shape == (50, 7)


def test_hydra_config_composes_and_dry_runs(checkpoint):
    config = compose_system_config(
        "infer",
        [
            "model=smolvla",
            f"ai.model.checkpoint={checkpoint}",
            "run.dry_run=true",
            "run.max_cycles=3",
            "+ai.data_store.metadata.task=pick up the red cube",
        ],
    )
    assert config.ai.model.type == ModelType.SMOL_VLA
    assert config.ai.model.target == "joshua.models.smolvla.SmolVLAModel"
    assert dict(config.ai.model.smolvla.camera_map) == {"front": "camera1", "wrist": "camera2"}
    assert config.ai.model.action_dim == len(config.robot.joints) == 7
    stats = run_dry(config)
    assert stats.cycles == 3 and stats.model_errors == 0 and stats.skipped == 0
    assert len(stats.latencies) == 3


def test_dry_run_preset_runs_with_a_tiny_checkpoint(checkpoint, repo_root):
    config = load_pbtxt(repo_root / "conf" / "presets" / "smolvla_tiny_dry.pbtxt")
    config.ai.model.checkpoint = str(checkpoint)
    config.run.max_cycles = 2
    stats = run_dry(finalize(config))
    assert stats.cycles == 2 and stats.model_errors == 0
    finalize(load_pbtxt(repo_root / "conf" / "presets" / "smolvla_gpu.pbtxt"))


def test_unknown_smolvla_field_is_a_config_error():
    with pytest.raises(ConfigError, match=r"ai\.model\.smolvla\.camra_map.*did you mean \"camera_map\""):
        compose_system_config("infer", ["model=smolvla", "+ai.model.smolvla.camra_map={}"])


def test_bench_runs_on_the_cpu(tmp_path):
    from bench.smolvla_latency import main

    results = main(
        [
            "--size",
            "tiny",
            "--device",
            "cpu",
            "--iters",
            "2",
            "--warmup",
            "0",
            "--image-hw",
            "96x128",
            "--variants",
            "ours-fp32-eager",
            "--out",
            str(tmp_path / "out"),
            "--workdir",
            str(tmp_path / "work"),
        ]
    )
    row = results["variants"]["ours-fp32-eager"]
    assert results["variants"]["stock"]["p50_ms"] > 0 and row["p50_ms"] > 0
    assert row["deviation"]["rel_l2_actions"] < 1e-5
    assert (tmp_path / "out" / "smolvla_bench.md").read_text().count("|") > 10


@pytest.mark.slow
@pytest.mark.ros
def test_infer_end_to_end_against_the_simulated_robot(checkpoint):
    """infer.py's path: the ROS 2 node + the MuJoCo sim robot (cameras, joint states), tiny model, CPU."""
    pytest.importorskip("rclpy")
    from joshua.inference import run_node

    config = compose_system_config(
        "infer",
        [
            "model=smolvla",
            f"ai.model.checkpoint={checkpoint}",
            "run.with_sim=true",
            "run.max_cycles=3",
            "ai.model.enable_control=true",
            "+ai.data_store.metadata.task=pick up the red cube",
            # The path, not the latency: on the suite's busy 2-core box a tiny-SmolVLA call on the CPU
            # takes up to ~1.6 s, which the 0.5 s freshness guard, the 1 s deadline and the 2 s chunk
            # age rightly refuse (tests/ros/test_safety_node.py holds them to their defaults).
            "ai.model.max_input_age_ms=5000",
            "+ai.model.model_deadline_ms=10000",
            "ai.model.max_chunk_age_ms=10000",
        ],
    )
    stats = run_node(config)
    assert stats.cycles == 3 and stats.model_errors == 0 and stats.skipped == 0
    assert stats.actions_published == 3 * 50, "each chunk of 50 is queued and drained at the control rate"


@pytest.mark.gpu
def test_fast_bf16_cuda_graph_matches_stock_on_gpu(checkpoint):
    torch = pytest.importorskip("torch")
    if not torch.cuda.is_available():
        pytest.skip("needs CUDA")
    config = model_config(checkpoint, sampler="stock")
    config.device = "cuda:0"
    ref_model = build_model(config)
    config = model_config(checkpoint, dtype="bfloat16")
    config.device = "cuda:0"
    fast = build_model(config)
    obs = observation(seed=9)
    ref = ref_model.forward(obs)["action_chunk"]
    out = fast.forward(obs)["action_chunk"]
    out_again = fast.forward(obs)  # a replay of the captured graph
    assert np.linalg.norm(out - ref) / np.linalg.norm(ref) < 2e-2
    assert out_again["action_chunk"].shape == ref.shape
