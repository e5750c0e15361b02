"""JOSHUA models: importing this package registers every built-in model with ModelRegistry.

Models with heavy dependencies (torch, LeRobot, JAX) register lazily: their modules import those
libraries only inside methods, so `import joshua.models` stays cheap.
"""

from joshua.models.act import ACTModel  # registers ACT (LeRobot); torch/lerobot load on first use
from joshua.models.base import ModelBase, ModelConfig
from joshua.models.observation import Observation
from joshua.models.ppo_policy import PPOPolicyModel  # registers PPO_POLICY; JAX loads on first use
from joshua.models.random_noise import RandomNoiseModel
from joshua.models.registry import ModelRegistry, ModelType, build_model
from joshua.models.smolvla import SmolVLAModel  # registers SMOL_VLA; torch/lerobot load on first use

__all__ = [
    "ACTModel",
    "ModelBase",
    "ModelConfig",
    "ModelRegistry",
    "ModelType",
    "Observation",
    "PPOPolicyModel",
    "RandomNoiseModel",
    "SmolVLAModel",
    "build_model",
]
