"""The policy side of a fine-tune: LeRobot's policy config from our settings, and the check that a
checkpoint's inputs and outputs fit the dataset before any weights load.

A config comes from a checkpoint's config.json (`PreTrainedConfig.from_pretrained`, policy.path or
a resumed run) or from the registered config class of `policy.type` (from scratch); in both cases
`policy.overrides` are applied as LeRobot's own command-line overrides (draccus `--key=value`), so
types, nested fields and `__post_init__` checks behave exactly as with `lerobot-train --policy.key=value`.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

from google.protobuf import json_format

from joshua.config.errors import ConfigError
from joshua.proto import joshua_pb2

log = logging.getLogger(__name__)

PRETRAINED_MODEL_DIR = "pretrained_model"  # lerobot.utils.constants.PRETRAINED_MODEL_DIR


def resolve_device(device: str) -> str:
    import torch

    if device in ("", "auto"):
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(f"ai.training.lerobot.device {device!r}: torch sees no CUDA device here; use cpu")
    return device


def find_pretrained(path: str) -> Path:
    """A pretrained_model folder: the folder itself, <dir>/pretrained_model, a run's last checkpoint,
    or a hub id already in the local HF cache (nothing downloads)."""
    given = Path(path).expanduser()
    for candidate in (given, given / PRETRAINED_MODEL_DIR, given / "checkpoints" / "last" / PRETRAINED_MODEL_DIR):
        if (candidate / "config.json").is_file():
            return candidate.resolve()
    if not given.exists() and path.count("/") == 1 and not path.startswith((".", "/", "~")):
        from huggingface_hub import snapshot_download

        try:
            return Path(snapshot_download(path, local_files_only=True))
        except Exception:  # not in the cache
            pass
    raise FileNotFoundError(
        f"ai.training.lerobot.policy.path {path!r}: no policy checkpoint (config.json) in {given}, "
        f"{given}/{PRETRAINED_MODEL_DIR} or {given}/checkpoints/last/{PRETRAINED_MODEL_DIR}, and not a hub id "
        "in the local HF cache; nothing is downloaded at run time (fetch a hub id beforehand on a machine with "
        f"network: `hf download {path}`), or set policy.path='' to train from scratch"
    )


def _cli_value(value: Any) -> str:
    if value is None:
        return "null"   # draccus' None (str(None) would be the string "None")
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float) and value.is_integer():
        return str(int(value))  # protobuf Struct numbers are doubles; chunk_size 10.0 must parse as int
    if isinstance(value, list):
        return json.dumps([int(v) if isinstance(v, float) and v.is_integer() else v for v in value])
    return str(value)


def override_args(overrides: dict[str, Any], prefix: str = "") -> list[str]:
    """{"chunk_size": 10, "a": {"b": 1}} → ["--chunk_size=10", "--a.b=1"] (draccus' override syntax)."""
    args = []
    for key, value in overrides.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            args += override_args(value, f"{name}.")
        else:
            args.append(f"--{name}={_cli_value(value)}")
    return args


def make_config(settings: joshua_pb2.LeRobotTrainingConfig, device: str, pretrained: Path | None):
    """LeRobot's PreTrainedConfig: from `pretrained` (a checkpoint) or `policy.type`, plus overrides."""
    import draccus
    import lerobot.policies  # noqa: F401 - registers the policy config classes
    from lerobot.configs import PreTrainedConfig

    policy = settings.policy
    overrides = json_format.MessageToDict(policy.overrides) if policy.HasField("overrides") else {}
    args = override_args(overrides)
    try:
        if pretrained is not None:
            saved_type = json.loads((Path(pretrained) / "config.json").read_text()).get("type")
            if policy.type and saved_type != policy.type:   # before the overrides, which are that type's fields
                raise ConfigError(
                    f"ai.training.lerobot.policy.type is {policy.type!r} but the checkpoint {pretrained} is a "
                    f"{saved_type!r} policy; set policy={saved_type} or leave policy.type empty"
                )
            config = PreTrainedConfig.from_pretrained(pretrained, cli_overrides=args)
            config.pretrained_path = pretrained
        else:
            if not policy.type:
                raise ConfigError(
                    "ai.training.lerobot.policy: give policy.type (policy=smolvla|act|diffusion) to train "
                    "from scratch, or policy.path to fine-tune a checkpoint"
                )
            try:
                config_class = PreTrainedConfig.get_choice_class(policy.type)
            except Exception:
                known = ", ".join(sorted(PreTrainedConfig.get_known_choices()))
                raise ConfigError(
                    f"ai.training.lerobot.policy.type {policy.type!r} is not a LeRobot policy type; known: {known}"
                ) from None
            config = draccus.parse(config_class, args=args)
    except draccus.utils.ParsingError as err:
        cause = err.__cause__ or err
        raise ConfigError(f"ai.training.lerobot.policy.overrides {overrides}: {cause}") from err
    except SystemExit as err:   # draccus' argparse exits on a field the config class does not have
        raise ConfigError(f"ai.training.lerobot.policy.overrides {overrides}: not all are fields of LeRobot's "
                          f"{policy.type or 'checkpoint'} policy config (its usage is printed above)") from err
    config.device = device
    config.push_to_hub = False
    if settings.amp:
        config.use_amp = True
    return config


def check_features(config, dataset_meta, rename_map: dict[str, str], dataset_root: Path) -> None:
    """A checkpoint's cameras, state and action sizes against the dataset; the error names both sides.

    A policy built from scratch takes its features from the dataset, so only checkpoints are checked.
    """
    from lerobot.configs import FeatureType
    from lerobot.utils.feature_utils import dataset_to_policy_features

    if config.pretrained_path is None:
        return
    features = {rename_map.get(k, k): v for k, v in dataset_to_policy_features(dataset_meta.features).items()}
    where = f"dataset {dataset_root} and policy {config.pretrained_path}"
    problems = []
    want_cams = sorted(k for k, v in config.input_features.items() if v.type is FeatureType.VISUAL)
    have_cams = sorted(k for k, v in features.items() if v.type is FeatureType.VISUAL)
    missing = [c for c in want_cams if c not in have_cams]
    if missing:
        problems.append(
            f"cameras: the policy takes {want_cams}, the dataset has {have_cams} (missing {missing}); map "
            "dataset cameras to the policy's with ai.training.lerobot.rename_map {dataset_key: policy_key}"
        )
    for name, want in (("observation.state", config.robot_state_feature), ("action", config.action_feature)):
        have = features.get(name)
        if want is None:
            continue
        if have is None:
            problems.append(f"{name}: the policy takes shape {tuple(want.shape)}, the dataset has no {name!r}")
        elif tuple(have.shape) != tuple(want.shape):
            problems.append(
                f"{name}: the policy takes shape {tuple(want.shape)}, the dataset has {tuple(have.shape)}"
            )
    if problems:
        raise ValueError(f"{where} do not fit: " + "; ".join(problems))
