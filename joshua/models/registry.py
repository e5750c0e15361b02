"""ModelRegistry: the singleton map from ModelType to model class (the design document's registry).

Two ways in, one result: `@ModelRegistry.register(ModelType.X)` keys a class by its proto enum, and
a config's `target` (Hydra's `_target_`) names a class path. `build_model` takes either and checks
that they agree, so both paths give the same class and the same ModelConfig.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from joshua.config.enums import model_type_name
from joshua.config.errors import ConfigError
from joshua.models.base import ModelBase, ModelConfig, model_config_from
from joshua.proto import joshua_pb2

ModelType = joshua_pb2.ModelType


class ModelRegistry:
    """Singleton registry mapping ModelType enum to model classes."""

    _instance: ModelRegistry | None = None
    _registry: dict[int, type[ModelBase]] = {}

    @classmethod
    def instance(cls) -> ModelRegistry:
        if cls._instance is None:
            cls._instance = cls()
        return cls._instance

    @classmethod
    def register(cls, model_type: int) -> Callable[[type[ModelBase]], type[ModelBase]]:
        """Decorator to register a model class under `model_type`."""

        def decorator(model_cls: type[ModelBase]) -> type[ModelBase]:
            if not (isinstance(model_cls, type) and issubclass(model_cls, ModelBase)):
                raise TypeError(f"{model_cls!r} must subclass ModelBase to be registered")
            existing = cls._registry.get(int(model_type))
            if existing is not None and existing.__qualname__ != model_cls.__qualname__:
                raise ValueError(
                    f"model type {model_type_name(model_type)} is already registered to "
                    f"{existing.__module__}.{existing.__qualname__}"
                )
            cls._registry[int(model_type)] = model_cls
            model_cls.model_type = int(model_type)
            return model_cls

        return decorator

    def registered(self) -> dict[str, type[ModelBase]]:
        return {model_type_name(t): c for t, c in sorted(self._registry.items())}

    def get_class(self, model_type: int) -> type[ModelBase]:
        if int(model_type) not in self._registry:
            known = ", ".join(self.registered()) or "none"
            raise ValueError(
                f"Unknown model type: {model_type_name(model_type)}; registered types: {known}"
            )
        return self._registry[int(model_type)]

    def get_model(self, model_type: int, config: ModelConfig) -> ModelBase:
        """Instantiate and return a model by type."""
        return self.get_class(model_type)(config)


def resolve_model_class(config: ModelConfig) -> type[ModelBase]:
    """The class a config asks for, by `type`, by `target`, or both (which must agree)."""
    registry = ModelRegistry.instance()
    target_cls = None
    if config.target:
        from hydra.utils import get_class

        try:
            target_cls = get_class(config.target)
        except Exception as err:  # hydra wraps import errors in its own types
            raise ConfigError(f"ai.model.target: cannot import {config.target!r}: {err}") from err
        if not (isinstance(target_cls, type) and issubclass(target_cls, ModelBase)):
            raise ConfigError(f"ai.model.target: {config.target!r} is not a ModelBase subclass")
    if config.type == ModelType.UNKNOWN_MODEL:
        if target_cls is None:
            raise ConfigError(
                "ai.model.type is required (or ai.model.target); registered types: "
                + ", ".join(registry.registered())
            )
        return target_cls
    try:
        type_cls = registry.get_class(config.type)
    except ValueError as err:
        if target_cls is not None and getattr(target_cls, "model_type", None) is None:
            return target_cls  # an unregistered plugin named by class path only
        raise ConfigError(f"ai.model.type: {err}") from err
    if target_cls is not None and target_cls is not type_cls:
        raise ConfigError(
            f"ai.model.target {config.target!r} disagrees with ai.model.type "
            f"{model_type_name(config.type)} (registered to {type_cls.__module__}.{type_cls.__qualname__})"
        )
    return type_cls


def build_model(config: ModelConfig | dict[str, Any]) -> ModelBase:
    """Build the model a ModelConfig describes (the node's and the CLI's single way in)."""
    config = model_config_from(config)
    return resolve_model_class(config)(config)
