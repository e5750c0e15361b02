"""Compose Hydra configs from conf/ without @hydra.main (tests, benches, notebooks)."""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from joshua.config.compile import compile_config
from joshua.config.removed import check_overrides
from joshua.config.validate import finalize
from joshua.proto import joshua_pb2

CONF_DIR = Path(__file__).resolve().parents[2] / "conf"


def register_resolvers() -> None:
    """OmegaConf resolvers the YAML uses: ${len:${robot.joints}}."""
    if not OmegaConf.has_resolver("len"):
        OmegaConf.register_new_resolver("len", lambda value: len(value))


def compose(config_name: str, overrides: list[str] | None = None) -> DictConfig:
    """The DictConfig `python <config_name>.py <overrides>` would see."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    check_overrides(list(overrides or []))
    register_resolvers()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return hydra_compose(config_name=config_name, overrides=list(overrides or []))


def compose_system_config(config_name: str, overrides: list[str] | None = None) -> joshua_pb2.SystemConfig:
    return finalize(compile_config(compose(config_name, overrides)))
