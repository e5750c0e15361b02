"""ModelBase: the four-step contract every JOSHUA model implements (see the design document).

handle_input → preprocess_input → inference → postprocess_output, chained by `forward`. The node
calls only `forward`, so any model that fills in the four steps runs without changes to the node.
"""

from __future__ import annotations

import logging
from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from joshua.models.observation import Observation
from joshua.proto import joshua_pb2

log = logging.getLogger(__name__)

ModelConfig = joshua_pb2.ModelConfig


def model_config_from(config: ModelConfig | dict[str, Any] | None = None, **fields: Any) -> ModelConfig:
    """Accept a ModelConfig message, a dict, or keyword fields (what Hydra's instantiate passes)."""
    from joshua.config.compile import dict_to_message

    if isinstance(config, ModelConfig):
        if fields:
            raise TypeError("pass either a ModelConfig or keyword fields, not both")
        return config
    from omegaconf import Container, OmegaConf

    data = dict(config or {})
    data.update(fields)
    data = {k: OmegaConf.to_container(v, resolve=True) if isinstance(v, Container) else v for k, v in data.items()}
    return dict_to_message(data, ModelConfig())


class ModelBase(ABC):
    """Abstract base class for all JOSHUA AI models.

    Subclasses get `self.config` (a joshua.ModelConfig message) and `self.device` (resolved from
    config.device: "cpu", "cuda:N" or "auto"). Optional: set `joint_lower`/`joint_upper` via
    `set_joint_limits` so `postprocess_output` implementations can clip with `self.clip`.
    """

    def __init__(self, config: ModelConfig | dict[str, Any] | None = None, **fields: Any):
        self.config = model_config_from(config, **fields)
        if not self.config.target:  # record which class built it (Hydra strips `_target_` from kwargs)
            recorded = ModelConfig()
            recorded.CopyFrom(self.config)
            recorded.target = f"{type(self).__module__}.{type(self).__qualname__}"
            self.config = recorded
        self.device = self._resolve_device()
        self.joint_lower: np.ndarray | None = None
        self.joint_upper: np.ndarray | None = None

    def _resolve_device(self) -> str:
        """"auto" → cuda:0 where torch sees a GPU, else cpu; without torch installed, cpu."""
        device = self.config.device or "cpu"
        if device != "auto":
            return device
        try:
            import torch
        except ImportError:
            return "cpu"
        return "cuda:0" if torch.cuda.is_available() else "cpu"

    @property
    def action_dim(self) -> int:
        return int(self.config.action_dim)

    def set_joint_limits(self, lower: np.ndarray, upper: np.ndarray) -> None:
        self.joint_lower = np.asarray(lower, dtype=np.float64)
        self.joint_upper = np.asarray(upper, dtype=np.float64)

    def clip(self, actions: np.ndarray) -> np.ndarray:
        """Clip to the joint limits along the last axis, where they are known."""
        if self.joint_lower is None or self.joint_upper is None:
            return actions
        return np.clip(actions, self.joint_lower, self.joint_upper)

    @abstractmethod
    def handle_input(self, observation: Observation) -> dict:
        """Turn the cycle's Observation into a model-friendly dict."""

    @abstractmethod
    def preprocess_input(self, raw_input: dict) -> Any:
        """Normalize, resize, tokenize, or batch inputs for inference."""

    @abstractmethod
    def inference(self, processed_input: Any) -> Any:
        """Run the forward pass / model prediction."""

    @abstractmethod
    def postprocess_output(self, raw_output: Any) -> dict:
        """Convert model output to an action dict: {"actions": (action_dim,)}, optionally
        {"action_chunk": (T, action_dim)} for chunked models."""

    def forward(self, observation: Observation) -> dict:
        """Full pipeline: handle -> preprocess -> infer -> postprocess."""
        raw = self.handle_input(observation)
        processed = self.preprocess_input(raw)
        output = self.inference(processed)
        return self.postprocess_output(output)

    def close(self) -> None:  # noqa: B027 - optional hook, deliberately not abstract
        """Release resources (GPU memory, files). The node calls it at shutdown."""
