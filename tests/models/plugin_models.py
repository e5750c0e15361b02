"""A model defined outside joshua, the way a user adds one: subclass, decorate, configure.

Type 1001 is outside proto/joshua.proto's enum (plugin range >= 1000), so no core file changes.
"""

from __future__ import annotations

import numpy as np

from joshua.models import ModelBase, ModelRegistry, Observation

ECHO_MODEL_TYPE = 1001


@ModelRegistry.register(ECHO_MODEL_TYPE)
class EchoJointsModel(ModelBase):
    """Commands the current joint positions plus a configured offset (custom_params.offset)."""

    calls = 0

    def __init__(self, config=None, **fields):
        super().__init__(config, **fields)
        self.offset = float(self.config.custom_params["offset"]) if "offset" in self.config.custom_params else 0.0

    def handle_input(self, observation: Observation) -> dict:
        return {"joints": observation.joint_positions}

    def preprocess_input(self, raw_input: dict) -> np.ndarray:
        return np.asarray(raw_input["joints"], dtype=np.float64)

    def inference(self, processed_input: np.ndarray) -> np.ndarray:
        type(self).calls += 1
        return processed_input + self.offset

    def postprocess_output(self, raw_output: np.ndarray) -> dict:
        return {"actions": self.clip(raw_output)}
