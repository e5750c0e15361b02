"""The dataset side of a fine-tune: find a LeRobot v3 dataset on disk, say clearly when it is not
one, split its episodes into training and validation, and describe it for the tracker.

Opening and frame loading are LeRobot's (`LeRobotDatasetMetadata`, `lerobot.datasets.factory.make_dataset`
with the policy's delta timestamps); this module only decides which episodes go where.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from joshua.config.errors import ConfigError
from joshua.proto import joshua_pb2

INFO = "meta/info.json"
SUPPORTED_VERSION = "v3"  # codebase_version v3.x: what record.py writes and lerobot 0.6 reads


@dataclass(frozen=True)
class DatasetSource:
    """Where the dataset is and which episodes train and validate."""

    root: Path
    repo_id: str
    info: dict[str, Any]
    train_episodes: list[int]
    val_episodes: list[int]

    @property
    def info_sha256(self) -> str:
        return hashlib.sha256((self.root / INFO).read_bytes()).hexdigest()


def open_source(settings: joshua_pb2.LeRobotTrainingConfig.Dataset) -> DatasetSource:
    """Check the folder is a LeRobot v3 dataset and resolve the episode split (errors name the field;
    joshua.config.validate has already checked what needs no disk: root given, split disjoint)."""
    root = Path(settings.root).expanduser().resolve()
    if not root.is_dir():
        raise FileNotFoundError(
            f"ai.training.lerobot.dataset.root {settings.root!r}: no such folder ({root}); record one with "
            "`python record.py` (docs/data_collection.md) or give the folder that holds meta/info.json"
        )
    info_path = root / INFO
    if not info_path.is_file():
        raise ValueError(
            f"ai.training.lerobot.dataset.root {settings.root!r} is not a LeRobot dataset: {info_path} is missing "
            "(a LeRobot v3 dataset has meta/info.json, meta/episodes/, data/ and videos/)"
        )
    info = json.loads(info_path.read_text())
    version = str(info.get("codebase_version", "unknown"))
    if not version.startswith(SUPPORTED_VERSION):
        raise ValueError(
            f"ai.training.lerobot.dataset.root {settings.root!r} is a LeRobot {version} dataset; this backend "
            "reads v3.0 (what record.py writes). Convert a v2.1 dataset with "
            "`python -m lerobot.scripts.convert_dataset_v21_to_v30 --repo-id=<id> --root=<folder>`"
        )
    total = int(info.get("total_episodes", 0))
    if total == 0:
        raise ValueError(f"ai.training.lerobot.dataset.root {settings.root!r}: the dataset has no episodes")
    train, val = split_episodes(total, list(settings.episodes), list(settings.val_episodes))
    return DatasetSource(root, settings.repo_id or f"local/{root.name}", info, train, val)


def split_episodes(total: int, episodes: list[int], val_episodes: list[int]) -> tuple[list[int], list[int]]:
    """Training episodes (given, or all that are not held out) and validation episodes (disjoint)."""
    for field, chosen in (("episodes", episodes), ("val_episodes", val_episodes)):
        outside = sorted(e for e in chosen if e >= total)
        if outside:
            raise ConfigError(
                f"ai.training.lerobot.dataset.{field}: episodes {outside} do not exist; the dataset has "
                f"episodes 0..{total - 1}"
            )
    held_out = set(val_episodes)
    train = sorted(set(episodes)) if episodes else [e for e in range(total) if e not in held_out]
    if not train:
        raise ConfigError(
            f"ai.training.lerobot.dataset.val_episodes {sorted(held_out)} leaves no training episode "
            f"(the dataset has {total})"
        )
    return train, sorted(held_out)


def identity(source: DatasetSource, train_frames: int, val_frames: int) -> dict[str, Any]:
    """What a run trained on, as tracker params: enough to tell two datasets (or splits) apart."""
    info = source.info
    cameras = [k for k, v in info["features"].items() if v.get("dtype") in ("video", "image")]
    return {
        "dataset.root": str(source.root),
        "dataset.repo_id": source.repo_id,
        "dataset.codebase_version": info.get("codebase_version", ""),
        "dataset.robot_type": info.get("robot_type") or "",
        "dataset.fps": info.get("fps"),
        "dataset.episodes": int(info.get("total_episodes", 0)),
        "dataset.frames": int(info.get("total_frames", 0)),
        "dataset.train_episodes": ",".join(map(str, source.train_episodes)),
        "dataset.val_episodes": ",".join(map(str, source.val_episodes)),
        "dataset.train_frames": train_frames,
        "dataset.val_frames": val_frames,
        "dataset.cameras": ",".join(cameras),
        "dataset.info_sha256": source.info_sha256,
    }
