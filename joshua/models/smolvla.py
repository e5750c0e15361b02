"""SmolVLA (LeRobot's vision-language-action policy) behind ModelBase.

One control cycle: an Observation (camera images, joint positions, task text) becomes LeRobot's raw
observation dict, goes through the checkpoint's own pre-processor pipeline (`make_pre_post_processors`:
rename, batch, newline + tokenise the task, device, normalise), the policy samples a whole action chunk
under `torch.inference_mode()`, and the post-processor unnormalises it. The chunk (the node queues it)
and its first action come back clipped to the joint limits.

Sampling goes through `joshua.models.smolvla_fast` by default (same function as
`SmolVLAPolicy.predict_action_chunk`, with a static KV cache, bf16 and a CUDA graph on a GPU);
`smolvla { sampler: "stock" }` runs LeRobot's method as is.

torch and lerobot are imported inside methods only, so `import joshua.models` stays cheap.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import numpy as np

from joshua.models.base import ModelBase, ModelConfig
from joshua.models.observation import Observation
from joshua.models.registry import ModelRegistry, ModelType

log = logging.getLogger(__name__)

DEFAULT_CHECKPOINT = "lerobot/smolvla_base"
IMAGE_PREFIX = "observation.images."
SAMPLERS = ("fast", "stock")


def _hub_cache_dir() -> str:
    from huggingface_hub import constants

    return str(constants.HF_HUB_CACHE)


def resolve_checkpoint(checkpoint: str) -> Path:
    """A local checkpoint folder, or a hub id already in the local HF cache; never downloads.

    lerobot-train's run folders are accepted too: <run>/checkpoints/last/pretrained_model is used.
    """
    name = checkpoint or DEFAULT_CHECKPOINT
    path = Path(name).expanduser()
    for candidate in (path, path / "pretrained_model", path / "checkpoints" / "last" / "pretrained_model"):
        if (candidate / "config.json").is_file():
            return candidate.resolve()
    if path.exists():
        raise FileNotFoundError(
            f"ai.model.checkpoint {name!r}: folder has no config.json (looked in {path}, {path}/pretrained_model, "
            f"{path}/checkpoints/last/pretrained_model); give the pretrained_model folder lerobot-train writes"
        )
    looked = [str(path.resolve())]
    if name.count("/") == 1 and not name.startswith((".", "/", "~")):
        from huggingface_hub import snapshot_download
        from huggingface_hub.errors import LocalEntryNotFoundError

        try:
            return Path(snapshot_download(name, local_files_only=True))
        except (LocalEntryNotFoundError, FileNotFoundError, OSError):
            looked.append(f"HF cache {_hub_cache_dir()} (repo {name})")
    raise FileNotFoundError(
        f"ai.model.checkpoint {name!r} not found; looked in: {'; '.join(looked)}. Nothing is downloaded at run "
        "time: give a local folder (lerobot-train's .../checkpoints/last/pretrained_model, or a test checkpoint "
        "from `python -m joshua.tools.tiny_smolvla DIR`), or fetch the hub id into the HF cache beforehand "
        f"on a machine with network (`hf download {name}`)."
    )


def _relocate_backbone(policy_config, checkpoint: Path) -> None:
    """The saved config names the SmolVLM backbone by an absolute path; follow a moved checkpoint."""
    name = policy_config.vlm_model_name
    if not os.path.isabs(name) or Path(name).is_dir():
        return
    for candidate in (checkpoint / "backbone", checkpoint.parent / "backbone"):
        if (candidate / "config.json").is_file():
            log.info("SmolVLA backbone %s is gone; using %s beside the checkpoint", name, candidate)
            policy_config.vlm_model_name = str(candidate)
            return
    raise FileNotFoundError(
        f"{checkpoint}/config.json: vlm_model_name {name!r} does not exist (the SmolVLM backbone folder the policy "
        "was built on); restore it or put it at <checkpoint>/backbone"
    )


@ModelRegistry.register(ModelType.SMOL_VLA)
class SmolVLAModel(ModelBase):
    """LeRobot SmolVLA: multi-camera images + joint state + task text → an action chunk."""

    def __init__(self, config: ModelConfig | dict[str, Any] | None = None, **fields: Any):
        super().__init__(config, **fields)
        import torch
        from lerobot.configs import PreTrainedConfig
        from lerobot.policies import make_pre_post_processors
        from lerobot.policies.smolvla import SmolVLAPolicy

        from joshua.models.smolvla_fast import FastSmolVLASampler, resolve_dtype

        params = self.config.smolvla
        self.sampler_name = params.sampler or "fast"
        if self.sampler_name not in SAMPLERS:
            raise ValueError(
                f"ai.model.smolvla.sampler {params.sampler!r} is not known; allowed: {', '.join(SAMPLERS)}"
            )
        dtype_name = params.dtype or "float32"
        if dtype_name == "auto":  # bfloat16 where it pays (a GPU), float32 on the CPU
            dtype_name = (
                "bfloat16" if self.device.startswith("cuda") and self.sampler_name == "fast" else "float32"
            )
        if dtype_name == "tf32":
            torch.backends.cuda.matmul.allow_tf32 = True
            torch.backends.cudnn.allow_tf32 = True
            dtype = torch.float32
        else:
            dtype = resolve_dtype(dtype_name)
        if self.sampler_name == "stock" and dtype != torch.float32:
            raise ValueError(
                "ai.model.smolvla.dtype: the stock sampler runs the checkpoint's float32; use sampler fast"
            )

        self.checkpoint = resolve_checkpoint(self.config.checkpoint)
        policy_config = PreTrainedConfig.from_pretrained(self.checkpoint)
        if getattr(policy_config, "type", "smolvla") != "smolvla":
            raise ValueError(
                f"ai.model.checkpoint {self.checkpoint}: policy type {policy_config.type!r}, expected smolvla"
            )
        _relocate_backbone(policy_config, self.checkpoint)
        policy_config.device = self.device
        if params.num_steps:
            policy_config.num_steps = int(params.num_steps)
        self.policy = SmolVLAPolicy.from_pretrained(self.checkpoint, config=policy_config)
        self.policy.to(self.device).eval()
        self.preprocessor, self.postprocessor = make_pre_post_processors(
            policy_config,
            pretrained_path=str(self.checkpoint),
            preprocessor_overrides={
                "device_processor": {"device": self.device},
                "tokenizer_processor": {"tokenizer_name": policy_config.vlm_model_name},
            },
        )
        self.policy_config = policy_config
        self.image_keys = list(policy_config.image_features)
        self.state_dim = int(policy_config.robot_state_feature.shape[0])
        self.policy_action_dim = int(policy_config.action_feature.shape[0])
        if self.action_dim and self.action_dim != self.policy_action_dim:
            raise ValueError(
                f"ai.model.action_dim = {self.action_dim} but the checkpoint {self.checkpoint} predicts "
                f"{self.policy_action_dim}-dim actions (its output feature 'action')"
            )
        self.camera_map = self._camera_map(dict(params.camera_map))
        self.n_action_steps = int(policy_config.n_action_steps)
        self.robot_type = params.robot_type
        self.generator = torch.Generator(device=self.device).manual_seed(int(self.config.seed))
        self.fast = None
        if self.sampler_name == "fast":
            self.fast = FastSmolVLASampler(
                self.policy, dtype=dtype, cuda_graph=not params.eager, compile=params.compile
            )
        elif params.compile:
            raise ValueError(
                "ai.model.smolvla.compile applies to sampler fast; the stock sampler is LeRobot's own"
            )
        log.info(
            "SmolVLA %s on %s: sampler %s, %s, cameras %s, chunk %d (%d queued), %d flow steps",
            self.checkpoint,
            self.device,
            self.sampler_name,
            dtype_name,
            self.camera_map,
            policy_config.chunk_size,
            self.n_action_steps,
            policy_config.num_steps,
        )

    # --------------------------------------------------------------------------------------- config
    def _camera_map(self, configured: dict[str, str]) -> dict[str, str]:
        """robot camera name → policy image key; an empty map means the names are the same."""
        expected = set(self.image_keys)
        if not configured:
            return {key[len(IMAGE_PREFIX) :]: key for key in self.image_keys}
        mapping = {
            cam: key if key.startswith(IMAGE_PREFIX) else IMAGE_PREFIX + key
            for cam, key in configured.items()
        }
        unknown = sorted(set(mapping.values()) - expected)
        missing = sorted(expected - set(mapping.values()))
        if unknown or missing or len(set(mapping.values())) != len(mapping):
            raise ValueError(
                f"ai.model.smolvla.camera_map {configured} does not match the checkpoint's cameras: expected one "
                f"robot camera for each of {sorted(expected)}; unknown: {unknown}, unmapped: {missing}"
            )
        return mapping

    # ---------------------------------------------------------------------------------------- steps
    def handle_input(self, observation: Observation) -> dict:
        """Observation → LeRobot's raw observation dict (numpy), with the task and robot type."""
        given = sorted(observation.images)
        missing = [cam for cam in self.camera_map if cam not in observation.images]
        if missing:
            raise ValueError(
                f"SmolVLA expects cameras {sorted(self.camera_map)} (→ {[self.camera_map[c] for c in sorted(self.camera_map)]}); "
                f"the observation has {given}. Map robot cameras with ai.model.smolvla.camera_map "
                f"{{robot_name: policy_key}}; missing: {missing}"
            )
        raw: dict[str, Any] = {}
        for cam, key in self.camera_map.items():
            raw[key] = _rgb(observation.images[cam], cam)
        state = np.asarray(observation.joint_positions, dtype=np.float32).reshape(-1)
        if state.shape[0] != self.state_dim:
            raise ValueError(
                f"SmolVLA checkpoint {self.checkpoint} takes a {self.state_dim}-dim observation.state; the observation "
                f"has {state.shape[0]} joint positions ({observation.joint_names or 'unnamed'})"
            )
        raw["observation.state"] = state
        raw["task"] = observation.task
        raw["robot_type"] = self.robot_type
        return raw

    def preprocess_input(self, raw_input: dict) -> dict:
        """Tensors on the device (images CHW float in [0, 1], batch of 1), then LeRobot's pre-processor."""
        import torch

        observation: dict[str, Any] = {}
        with torch.inference_mode():
            for key, value in raw_input.items():
                if not isinstance(value, np.ndarray):
                    observation[key] = value
                    continue
                tensor = torch.from_numpy(value).to(self.device, non_blocking=True)
                if key.startswith(IMAGE_PREFIX):
                    tensor = (tensor.to(torch.float32) / 255.0).permute(2, 0, 1).contiguous()
                observation[key] = tensor.unsqueeze(0)
            batch = self.preprocessor(observation)
            noise = torch.randn(
                (1, self.policy_config.chunk_size, self.policy_config.max_action_dim),
                generator=self.generator,
                device=self.device,
                dtype=torch.float32,
            )
        return {"batch": batch, "noise": noise}

    def inference(self, processed_input: dict) -> Any:
        """A whole normalised action chunk (1, chunk_size, action_dim) under inference mode."""
        import torch

        batch, noise = processed_input["batch"], processed_input["noise"]
        with torch.inference_mode():
            if self.fast is not None:
                return self.fast.sample(batch, noise)
            return self.policy.predict_action_chunk(batch, noise=noise)

    def postprocess_output(self, raw_output: Any) -> dict:
        """Unnormalise (LeRobot's post-processor), keep n_action_steps, clip to the joint limits."""
        import torch

        with torch.inference_mode():
            chunk = self.postprocessor(raw_output)
        chunk = chunk[0, : self.n_action_steps].to(torch.float64).numpy()
        chunk = self.clip(chunk)
        return {"actions": chunk[0], "action_chunk": chunk}

    def close(self) -> None:
        import torch

        self.fast = None
        self.policy = None
        if torch.cuda.is_available():
            torch.cuda.empty_cache()


def _rgb(image: np.ndarray, camera: str) -> np.ndarray:
    """HxWx3 uint8 from HxWx3 / HxWx4 (alpha dropped) / HxW (grey replicated)."""
    image = np.asarray(image)
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    elif image.ndim == 3 and image.shape[2] == 4:
        image = image[:, :, :3]
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(
            f"camera {camera!r}: expected an HxWx3 (or HxWx4, HxW) image, got shape {image.shape}"
        )
    if image.dtype != np.uint8:
        raise ValueError(f"camera {camera!r}: expected uint8 pixels, got {image.dtype}")
    return np.ascontiguousarray(image)
