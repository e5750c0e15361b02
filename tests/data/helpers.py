"""Small builders shared by the data tests: a schema, a config and deterministic frames."""

from __future__ import annotations

import numpy as np

from joshua.data.episodes import CameraSpec, DatasetSchema, Frame
from joshua.proto import joshua_pb2

JOINTS = ("j0", "j1", "j2")


def schema(height: int = 24, width: int = 32, fps: float = 10.0, env_state_names: tuple[str, ...] = ()) -> DatasetSchema:
    return DatasetSchema(
        fps=fps,
        cameras=(CameraSpec("front", height, width), CameraSpec("wrist", height, width)),
        state_names=JOINTS,
        action_names=JOINTS,
        robot_type="test_arm",
        env_state_names=env_state_names,
    )


def store_config(fmt: str, **fields) -> joshua_pb2.DataStoreConfig:
    config = joshua_pb2.DataStoreConfig(format=joshua_pb2.DataStoreConfig.Format.Value(fmt), **fields)
    config.metadata["task"] = "reach"
    return config


def frame(episode: int, i: int, spec: DatasetSchema, smooth: bool = False) -> Frame:
    """Frame i of episode `episode`: smooth gradients (video-friendly) or random noise images, with
    an environment state when `spec` records one."""
    rng = np.random.default_rng(1000 * episode + i)
    images = {}
    for k, cam in enumerate(spec.cameras):
        if smooth:
            yy, xx = np.mgrid[0 : cam.height, 0 : cam.width]
            base = (xx * 4 + yy * 2 + 8 * i + 40 * k + 20 * episode) % 200 + 20
            images[cam.name] = np.repeat(base[..., None], 3, axis=2).astype(np.uint8)
        else:
            images[cam.name] = rng.integers(0, 256, size=cam.shape, dtype=np.uint8)
    return Frame(
        images=images,
        state=rng.normal(size=len(spec.state_names)).astype(np.float32),
        action=rng.normal(size=len(spec.action_names)).astype(np.float32),
        task=f"task {episode % 2}",
        stamp=1.7e9 + i / spec.fps,
        # drawn last, so frames of a schema without environment state are the ones they always were
        env_state=rng.normal(size=len(spec.env_state_names)).astype(np.float32) if spec.env_state_names else None,
    )
