"""A Hydra callback (train.yaml's `hydra.callbacks`) that checks a sweep's parameters before its first
job: a renamed key (`backend.learning_rate` in an old hparams_search file) fails once, naming the new
key (`algo.learning_rate`), instead of failing every job with Hydra's "not in struct"."""

from __future__ import annotations

from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from joshua.config.removed import check_overrides


class MovedKeysCheck(Callback):
    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        params = OmegaConf.select(config, "hydra.sweeper.params") or {}
        check_overrides([f"{key}=" for key in params], "hydra.sweeper.params: ")
