"""JOSHUA models: importing this package registers every built-in model with ModelRegistry.

Models with heavy dependencies (torch, LeRobot, JAX) register lazily: their modules import those
libraries only inside methods, so `import joshua.models` stays cheap.
"""

from joshua.models.base import ModelBase, ModelConfig
from joshua.models.observation import Observation
from joshua.models.random_noise import RandomNoiseModel
from joshua.models.registry import ModelRegistry, ModelType, build_model

__all__ = [
    "ModelBase",
    "ModelConfig",
    "ModelRegistry",
    "ModelType",
    "Observation",
    "RandomNoiseModel",
    "build_model",
]
