"""joshua.data.preload: a LeRobot v3 dataset decoded once into memory gives LeRobot's own items —
every key, dtype and value — for the windows ACT (an action chunk) and diffusion (an observation
history with padding at the episode's start) ask for, on all episodes and on a subset."""

from __future__ import annotations

import pytest
import torch

from tests.train.test_lerobot_finetune import record_dataset

pytest.importorskip("lerobot")
FPS = 10.0   # record_dataset's rate

WINDOWS = {
    "act": {"action": [i / FPS for i in range(6)]},
    "diffusion": {"observation.images.front": [-1 / FPS, 0.0], "observation.images.wrist": [-1 / FPS, 0.0],
                  "observation.state": [-1 / FPS, 0.0], "action": [i / FPS for i in range(-1, 4)]},
}


@pytest.fixture(scope="module")
def dataset_root(tmp_path_factory):
    return record_dataset(tmp_path_factory.mktemp("preload") / "demos", episodes=3, length=12)


def lerobot_dataset(root, window, episodes, uint8):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from joshua.data.writers.lerobot import video_backend

    return LeRobotDataset(f"local/{root.name}", root=root, delta_timestamps=window, episodes=episodes,
                          video_backend=video_backend(), return_uint8=uint8)


def assert_same_item(expected: dict, got: dict) -> None:
    assert expected.keys() == got.keys()
    for key, value in expected.items():
        if isinstance(value, torch.Tensor):
            assert got[key].dtype == value.dtype and got[key].shape == value.shape, key
            assert torch.equal(got[key], value), key
        else:
            assert got[key] == value, key


@pytest.mark.parametrize("policy", sorted(WINDOWS))
@pytest.mark.parametrize("episodes", [None, [0, 2]])
@pytest.mark.parametrize("uint8", [True, False])
def test_preloaded_items_are_lerobots_items(dataset_root, policy, episodes, uint8):
    from joshua.data.preload import PreloadedDataset, preload

    reference = lerobot_dataset(dataset_root, WINDOWS[policy], episodes, uint8)
    preloaded = preload(lerobot_dataset(dataset_root, WINDOWS[policy], episodes, uint8))
    assert isinstance(preloaded, PreloadedDataset)
    assert len(preloaded) == len(reference) == preloaded.num_frames
    for idx in range(len(reference)):   # every frame: episode starts and ends carry the padding
        assert_same_item(reference[idx], preloaded[idx])
    if policy == "diffusion":   # the first frame of an episode looks one step back: padded
        assert preloaded[0]["observation.state_is_pad"].tolist() == [True, False]


def test_a_dataset_over_the_memory_share_is_read_per_sample(dataset_root, monkeypatch):
    from joshua.data import preload as module

    dataset = lerobot_dataset(dataset_root, WINDOWS["act"], None, True)
    monkeypatch.setattr(module, "free_memory_bytes", lambda: 1000)
    assert module.preload(dataset) is dataset
