"""RandomNoise: uniform random actions, for validating the whole pipeline without a GPU or weights."""

from __future__ import annotations

from typing import Any

import numpy as np

from joshua.models.base import ModelBase, ModelConfig
from joshua.models.observation import Observation
from joshua.models.registry import ModelRegistry, ModelType


@ModelRegistry.register(ModelType.RANDOM_NOISE)
class RandomNoiseModel(ModelBase):
    """Test model generating random action values in [noise_lower_bound, noise_upper_bound]."""

    def __init__(self, config: ModelConfig | dict[str, Any] | None = None, **fields: Any):
        super().__init__(config, **fields)
        params = self.config.random_noise
        if self.config.HasField("random_noise"):
            self.lower, self.upper = params.noise_lower_bound, params.noise_upper_bound
        else:
            self.lower, self.upper = -1.0, 1.0
        if self.lower > self.upper:
            raise ValueError(
                f"ai.model.random_noise: noise_lower_bound {self.lower} > noise_upper_bound {self.upper}"
            )
        if self.action_dim <= 0:
            raise ValueError("ai.model.action_dim must be > 0 for RANDOM_NOISE")
        self.rng = np.random.default_rng(self.config.seed)

    def handle_input(self, observation: Observation) -> dict:
        return {}  # no input processing needed

    def preprocess_input(self, raw_input: dict) -> None:
        return None  # no preprocessing needed

    def inference(self, processed_input: None) -> np.ndarray:
        return self.rng.uniform(self.lower, self.upper, size=self.action_dim)

    def postprocess_output(self, raw_output: np.ndarray) -> dict:
        return {"actions": self.clip(raw_output)}
