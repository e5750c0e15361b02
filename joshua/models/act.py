"""ACT (LeRobot's action chunking transformer) behind ModelBase: the policy `backend=lerobot
policy=act` trains, driven on the robot by the same node as every model.

One control cycle: an Observation's camera images and joint positions become LeRobot's observation
batch, pass the checkpoint's own pre-processor (device, normalise), `predict_action_chunk` gives
the whole chunk, the post-processor unnormalises it, and the first `n_action_steps` come back
clipped to the joint limits (the node queues them). Robot cameras map to the policy's image keys
by name (`front` → `observation.images.front`) unless `custom_params.camera_map` says otherwise.
A checkpoint trained on `observation.environment_state` (a dataset recorded with
`ai.data_store.environment_state`) gets it from the observation's extras named in
`custom_params.environment_state`, concatenated in that order (the recording's order).

torch and lerobot are imported inside methods only, so `import joshua.models` stays cheap.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
from google.protobuf import json_format

from joshua.models.base import ModelBase, ModelConfig
from joshua.models.observation import Observation
from joshua.models.registry import ModelRegistry, ModelType
from joshua.models.smolvla import IMAGE_PREFIX, _rgb, resolve_checkpoint

log = logging.getLogger(__name__)


@ModelRegistry.register(ModelType.ACT)
class ACTModel(ModelBase):
    """LeRobot ACT: camera images + joint state (+ environment state) → an action chunk."""

    def __init__(self, config: ModelConfig | dict[str, Any] | None = None, **fields: Any):
        super().__init__(config, **fields)
        import torch
        from lerobot.configs import PreTrainedConfig
        from lerobot.policies import make_pre_post_processors
        from lerobot.policies.act import ACTPolicy
        from lerobot.utils.constants import OBS_ENV_STATE

        if not self.config.checkpoint:
            raise ValueError("ai.model.checkpoint is required for ACT: a pretrained_model folder or a "
                             "backend=lerobot run dir")
        self.checkpoint = resolve_checkpoint(self.config.checkpoint)
        policy_config = PreTrainedConfig.from_pretrained(self.checkpoint)
        if policy_config.type != "act":
            raise ValueError(f"ai.model.checkpoint {self.checkpoint}: policy type {policy_config.type!r}, expected act")
        policy_config.device = self.device
        self.policy = ACTPolicy.from_pretrained(self.checkpoint, config=policy_config).to(self.device).eval()
        self.preprocessor, self.postprocessor = make_pre_post_processors(
            policy_config, pretrained_path=str(self.checkpoint),
            preprocessor_overrides={"device_processor": {"device": self.device}},
        )
        self.image_keys = list(policy_config.image_features)
        self.state_dim = int(policy_config.robot_state_feature.shape[0])
        policy_action_dim = int(policy_config.action_feature.shape[0])
        if self.action_dim and self.action_dim != policy_action_dim:
            raise ValueError(f"ai.model.action_dim = {self.action_dim} but the checkpoint {self.checkpoint} "
                             f"predicts {policy_action_dim}-dim actions")
        params = json_format.MessageToDict(self.config.custom_params) if self.config.HasField("custom_params") else {}
        self.camera_map = {cam: key if key.startswith(IMAGE_PREFIX) else IMAGE_PREFIX + key
                           for cam, key in (params.get("camera_map") or
                                            {k[len(IMAGE_PREFIX):]: k for k in self.image_keys}).items()}
        unmapped = sorted(set(self.image_keys) - set(self.camera_map.values()))
        if unmapped:
            raise ValueError(f"ai.model.custom_params.camera_map {self.camera_map} leaves the checkpoint's "
                             f"cameras {unmapped} without a robot camera")
        env_feature = policy_config.env_state_feature
        self.env_keys = [str(k) for k in params.get("environment_state") or []]
        self.env_dim = int(env_feature.shape[0]) if env_feature is not None else 0
        if self.env_dim and not self.env_keys:
            raise ValueError(f"ACT checkpoint {self.checkpoint} takes a {self.env_dim}-dim observation.environment_state: "
                             "name the inputs that make it in ai.model.custom_params.environment_state "
                             "(input topic keys, in the recording's order)")
        if self.env_keys and not self.env_dim:
            raise ValueError(f"ai.model.custom_params.environment_state {self.env_keys}: the checkpoint "
                             f"{self.checkpoint} takes no observation.environment_state")
        self._env_key = OBS_ENV_STATE
        self.n_action_steps = int(policy_config.n_action_steps)
        self._torch = torch
        log.info("ACT %s on %s: cameras %s, chunk %d (%d queued)", self.checkpoint, self.device, self.camera_map,
                 policy_config.chunk_size, self.n_action_steps)

    def handle_input(self, observation: Observation) -> dict:
        """Observation → LeRobot's raw observation dict (numpy images HxWx3 uint8, state)."""
        missing = [cam for cam in self.camera_map if cam not in observation.images]
        if missing:
            raise ValueError(f"ACT expects cameras {sorted(self.camera_map)}; the observation has "
                             f"{sorted(observation.images)} (missing {missing})")
        raw: dict[str, Any] = {key: _rgb(observation.images[cam], cam) for cam, key in self.camera_map.items()}
        state = np.asarray(observation.joint_positions, dtype=np.float32).reshape(-1)
        if state.shape[0] != self.state_dim:
            raise ValueError(f"ACT checkpoint {self.checkpoint} takes a {self.state_dim}-dim observation.state; "
                             f"the observation has {state.shape[0]} joint positions")
        raw["observation.state"] = state
        if self.env_keys:
            missing = [key for key in self.env_keys if key not in observation.extras]
            if missing:
                raise ValueError(f"ACT reads observation.environment_state from inputs {self.env_keys}; the "
                                 f"observation has {sorted(observation.extras)} (missing {missing})")
            env = np.concatenate([np.asarray(observation.extras[k], dtype=np.float32).reshape(-1) for k in self.env_keys])
            if env.shape[0] != self.env_dim:
                raise ValueError(f"ACT checkpoint {self.checkpoint} takes a {self.env_dim}-dim "
                                 f"observation.environment_state; inputs {self.env_keys} hold {env.shape[0]} values")
            raw[self._env_key] = env
        return raw

    def preprocess_input(self, raw_input: dict) -> dict:
        """Tensors (images CHW float in [0, 1], batch of 1), then the checkpoint's pre-processor."""
        torch = self._torch
        batch: dict[str, Any] = {}
        with torch.inference_mode():
            for key, value in raw_input.items():
                tensor = torch.from_numpy(value)
                if key.startswith(IMAGE_PREFIX):
                    tensor = (tensor.to(torch.float32) / 255.0).permute(2, 0, 1).contiguous()
                batch[key] = tensor.unsqueeze(0)
            return self.preprocessor(batch)

    def inference(self, processed_input: dict) -> Any:
        with self._torch.inference_mode():
            return self.policy.predict_action_chunk(processed_input)

    def postprocess_output(self, raw_output: Any) -> dict:
        """Unnormalise, keep n_action_steps, clip to the joint limits."""
        with self._torch.inference_mode():
            chunk = self.postprocessor(raw_output)
        chunk = self.clip(chunk[0, : self.n_action_steps].to(self._torch.float64).cpu().numpy())
        return {"actions": chunk[0], "action_chunk": chunk}
