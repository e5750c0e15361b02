"""A LeRobot v3 dataset decoded once into memory, for training on it.

`LeRobotDataset.__getitem__` seeks and decodes each camera's video and reads the action chunk from
Arrow on every sample: about 20 ms a sample on one core for two 128×128 AV1 cameras and a 100-step
chunk, which starves a GPU that needs a few thousand samples a second. A demonstration dataset of
the size imitation learning uses (tens of episodes) decodes into far less memory than a training
machine has, so `preload` decodes every frame once, with LeRobot's own decoder, and holds the
numeric columns as tensors; a sample is then a few tensor gathers. Items are the same as LeRobot's:
the same keys, dtypes and values, the same delta-timestamp windows and `*_is_pad` masks, the same
image transforms (tests/data/test_preload.py compares them item by item).

Datasets that would not fit (decoded frames over a quarter of the free memory), depth videos and
image (non-video) cameras are returned unchanged.
"""

from __future__ import annotations

import logging
import math
import os
from concurrent.futures import ThreadPoolExecutor

import torch

log = logging.getLogger(__name__)

MEMORY_SHARE = 0.25   # of the free memory, at most, for decoded frames


def free_memory_bytes() -> int:
    try:
        with open("/proc/meminfo") as f:
            fields = dict(line.split(":", 1) for line in f)
        return int(fields["MemAvailable"].split()[0]) * 1024
    except (OSError, KeyError, ValueError):
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES")


class PreloadedDataset(torch.utils.data.Dataset):
    """`dataset`'s items from memory. Keeps the attributes the training loop reads (meta, episodes,
    num_frames, absolute_to_relative_idx)."""

    def __init__(self, dataset, columns: dict[str, torch.Tensor], frames: dict[str, torch.Tensor]):
        reader = dataset._ensure_reader()
        self.meta = dataset.meta
        self.episodes = dataset.episodes
        self.absolute_to_relative_idx = dataset.absolute_to_relative_idx
        self.num_frames = len(columns["index"])
        self.num_episodes = dataset.num_episodes
        self._columns = columns
        self._frames = frames
        self._delta = {k: torch.tensor(v) for k, v in (reader.delta_indices or {}).items()}
        self._transforms = reader._image_transforms
        self._uint8 = reader._return_uint8   # what make_dataset asks for: the loop converts on the GPU
        episodes = self.meta.episodes
        self._ep_start = torch.tensor(episodes["dataset_from_index"])
        self._ep_end = torch.tensor(episodes["dataset_to_index"])
        index = columns["index"]
        self._to_relative = torch.full((int(index.max()) + 1,), -1, dtype=torch.long)
        self._to_relative[index] = torch.arange(len(index))
        self._tasks = list(self.meta.tasks.index)

    def __len__(self) -> int:
        return self.num_frames

    def __getitem__(self, idx: int) -> dict:
        item = {key: column[idx] for key, column in self._columns.items()}
        absolute, episode = int(item["index"]), int(item["episode_index"])
        start, end = int(self._ep_start[episode]), int(self._ep_end[episode])
        for key, delta in self._delta.items():
            wanted = absolute + delta
            item[f"{key}_is_pad"] = (wanted < start) | (wanted >= end)
            rows = self._to_relative[wanted.clamp(start, end - 1)]
            source = self._frames if key in self._frames else self._columns
            item[key] = source[key][rows]
        for key, frames in self._frames.items():
            image = item[key] if key in self._delta else frames[idx]
            if not self._uint8:
                image = image.float().div_(255.0)
            if key in self._delta and len(self._delta[key]) == 1:
                image = image.squeeze(0)     # LeRobot squeezes a one-frame window too
            item[key] = image
        if self._transforms is not None:
            for key in self.meta.camera_keys:
                item[key] = self._transforms(item[key])
        item["task"] = self._tasks[int(item["task_index"])]
        return item


def decoded_bytes(meta, num_frames: int) -> int:
    return num_frames * sum(math.prod(meta.features[key]["shape"]) for key in meta.video_keys)


def preload(dataset):
    """`dataset` (a LeRobotDataset) decoded into memory as a PreloadedDataset, or unchanged (logged)
    where it cannot or should not be."""
    from lerobot.datasets.video_utils import decode_video_frames

    meta = dataset.meta
    size = decoded_bytes(meta, dataset.num_frames)
    reason = None
    if meta.depth_keys:
        reason = "it has depth videos"
    elif set(meta.camera_keys) - set(meta.video_keys):
        reason = "it has image (non-video) cameras"
    elif size > MEMORY_SHARE * free_memory_bytes():
        reason = f"its decoded frames ({size / 2**30:.1f} GiB) would take over {MEMORY_SHARE:.0%} of the free memory"
    if reason:
        log.info("dataset decoded per sample, not preloaded: %s", reason)
        return dataset

    reader = dataset._ensure_reader()
    if reader.hf_dataset is None:
        reader.load_and_activate()
    hf = reader.hf_dataset
    names = [name for name in hf.column_names if name not in meta.video_keys]
    table = hf.with_format("torch", columns=names)[:]
    columns = {name: (table[name] if isinstance(table[name], torch.Tensor) else torch.stack(list(table[name])))
               for name in names}
    index, episode_index = columns["index"], columns["episode_index"]
    timestamps = columns["timestamp"]

    episodes = sorted(set(episode_index.tolist()))
    jobs = [(key, ep) for key in meta.video_keys for ep in episodes]

    def decode(job):
        key, ep = job
        rows = torch.nonzero(episode_index == ep).squeeze(1)
        offset = meta.episodes[ep][f"videos/{key}/from_timestamp"]
        path = dataset.root / meta.get_video_file_path(ep, key)
        ts = (timestamps[rows].double() + offset).tolist()
        return key, rows, decode_video_frames(path, ts, reader._tolerance_s, reader._video_backend, return_uint8=True)

    frames = {}
    for key in meta.video_keys:
        h, w, c = meta.features[key]["shape"]
        frames[key] = torch.empty((len(index), c, h, w), dtype=torch.uint8)
    with ThreadPoolExecutor(max_workers=min(16, os.cpu_count() or 1)) as pool:
        for key, rows, decoded in pool.map(decode, jobs):   # decoding releases the GIL
            frames[key][rows] = decoded.reshape(len(rows), *frames[key].shape[1:])
    for tensor in (*columns.values(), *frames.values()):
        tensor.share_memory_()   # DataLoader workers (spawned) map these, not copy them
    log.info("dataset preloaded: %d frames, %d camera(s), %.0f MiB of decoded frames", len(index),
             len(frames), sum(t.numel() for t in frames.values()) / 2**20)
    return PreloadedDataset(dataset, columns, frames)
