"""LEROBOT format: written by LeRobot itself (`LeRobotDataset.create/resume → add_frame →
save_episode → finalize`), v3.0 on disk, so `LeRobotDataset(repo_id, root=…)` and `lerobot-train`
read it as their own.

What we add is durability. LeRobot keeps one Parquet writer open across episodes and buffers
episode metadata, so a kill leaves footer-less Parquet and a dataset that no longer loads
(huggingface/lerobot#3522). Here every episode is saved and then *finalized* (files closed,
metadata flushed), and the dataset is reopened with `resume` for the next one — each episode gets
its own data/video/metadata files. Around each save a journal (`.joshua/journal/`: the file list
and a copy of the metadata files LeRobot rewrites) lets `open()` roll an interrupted save back, so
after SIGKILL at any point the dataset is exactly its completed episodes.

Video is encoded while recording by LeRobot's streaming encoder (PyAV threads; torchcodec is not
needed for writing), so the wait at an episode boundary is the flush of the last frames plus
metadata, not the encoding of the whole episode.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import shutil
import time
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from joshua.data.episodes import (
    DatasetSchema,
    Episode,
    EpisodeBuffer,
    EpisodeInfo,
    EpisodeWriter,
    Frame,
    StorageError,
)
from joshua.data.storage import JOSHUA_DIR, atomic_write_json, fsync_path

log = logging.getLogger(__name__)
os.environ.setdefault("SVT_LOG", "1")  # SVT-AV1 (LeRobot's default codec) prints its banner per video otherwise

INFO = "meta/info.json"
REWRITTEN = ("meta/info.json", "meta/stats.json", "meta/tasks.parquet")  # rewritten in place by each save
JOURNAL = f"{JOSHUA_DIR}/journal"
ENCODER_QUEUE_SECONDS = 4.0  # frames buffered per camera before LeRobot's encoder drops one


@cache
def video_backend() -> str:
    """'torchcodec' when it loads here, else 'pyav' (checked once; LeRobot's own check then stays quiet)."""
    try:
        import torchcodec.decoders  # noqa: F401
    except Exception as err:  # torchcodec raises RuntimeError/OSError when no FFmpeg it can load is installed
        log.info("torchcodec cannot load here (%s); LeRobot decodes with PyAV", type(err).__name__)
        # LeRobot logs the whole torchcodec traceback each time it picks a default backend
        logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)
        return "pyav"
    return "torchcodec"


@cache
def skip_noop_embedding() -> None:
    """Make LeRobot's per-episode `embed_images` free when it has nothing to embed.

    `save_episode` passes every episode through `datasets`' `embed_table_storage` row by row (a
    Python loop over all frames: ~1 s per 900 frames on the 2-core machine, inside the episode
    boundary). That function only touches columns whose feature needs storage embedding (image
    bytes); with video-only features it returns the table unchanged, so skipping it then is exact.
    Datasets with image features still go through LeRobot's own function.
    """
    from datasets.features.features import require_storage_embed
    from lerobot.datasets import dataset_writer

    original = dataset_writer.embed_images

    def embed_images(dataset):
        if not any(require_storage_embed(feature) for feature in dataset.features.values()):
            return dataset
        return original(dataset)

    dataset_writer.embed_images = embed_images


def lerobot_features(schema: DatasetSchema, use_videos: bool = True) -> dict[str, dict]:
    features: dict[str, dict] = {}
    for cam in schema.cameras:
        features[cam.key] = {
            "dtype": "video" if use_videos else "image",
            "shape": cam.shape,
            "names": ["height", "width", "channels"],
        }
    features["observation.state"] = {"dtype": "float32", "shape": (len(schema.state_names),), "names": list(schema.state_names)}
    features["action"] = {"dtype": "float32", "shape": (len(schema.action_names),), "names": list(schema.action_names)}
    return features


def _disarm(dataset: Any) -> None:
    """Close a LeRobotDataset whose save failed so that its __del__ safety nets (which flush
    buffered metadata) cannot write into the dataset after we rolled it back."""
    writer, meta = dataset.writer, dataset.meta
    dataset._is_finalized = True
    for owner in (writer, meta):
        pq_writer = getattr(owner, "_pq_writer", None)
        if pq_writer is not None:
            with contextlib.suppress(Exception):
                pq_writer.close()  # its file is new in this save: the rollback deletes it
            owner._pq_writer = None
    if writer is not None:
        with contextlib.suppress(Exception):
            writer.cancel_pending_videos()
        writer._finalized = True
    getattr(meta, "_metadata_buffer", []).clear()
    meta._finalized = True


def _files(root: Path) -> set[str]:
    out = set()
    for dirpath, dirs, files in os.walk(root):
        dirs[:] = [d for d in dirs if not d.startswith(".")]
        for name in files:
            out.add(os.path.relpath(os.path.join(dirpath, name), root).replace(os.sep, "/"))
    return out


def _is_temporary(rel: str) -> bool:
    """LeRobot's scratch: streaming-encoder temp dirs (mkdtemp in root) and PNG staging (images/)."""
    top = rel.split("/", 1)[0]
    return top.startswith("tmp") or top == "images"


class LeRobotWriter(EpisodeWriter):
    format_name = "lerobot"

    def __init__(self, root, schema, config):
        super().__init__(root, schema, config)
        self.repo_id = config.repo_id or f"local/{Path(root).name}"
        self.use_videos = not config.use_images
        self.dataset = None
        self.encoder_dropped = 0
        self._saved_episodes = 0  # while `dataset` is closed between episodes

    # -- opening and recovery ---------------------------------------------------------------------

    def _encoder_kwargs(self) -> dict[str, Any]:
        from lerobot.configs import RGBEncoderConfig

        kwargs: dict[str, Any] = {"video_backend": video_backend()}
        if self.use_videos and self.schema.cameras:
            kwargs["streaming_encoding"] = True
            kwargs["encoder_queue_maxsize"] = max(30, int(ENCODER_QUEUE_SECONDS * self.schema.fps))
            if self.config.video_codec:
                kwargs["rgb_encoder"] = RGBEncoderConfig(vcodec=self.config.video_codec)
        return kwargs

    def open(self) -> int:
        from lerobot.datasets import LeRobotDataset

        skip_noop_embedding()

        if (self.root / INFO).is_file():
            self.recover(self.root)
            self._check_features()
            self.dataset = LeRobotDataset.resume(self.repo_id, root=self.root, **self._encoder_kwargs())
        else:
            if self.root.exists():
                leftovers = [p for p in self.root.iterdir() if p.name != JOSHUA_DIR and not p.name.startswith("tmp")]
                if leftovers:
                    raise StorageError(
                        f"{self.root} exists and is not a LeRobot dataset (no {INFO}); "
                        "choose a new data_store.base_path or remove it"
                    )
                shutil.rmtree(self.root)  # only a crash's scratch: nothing was ever saved
            fps = self.schema.fps
            if abs(fps - round(fps)) > 1e-9:
                raise StorageError(f"data_store.fps = {fps}: LeRobot datasets need a whole number of frames per second")
            self.dataset = LeRobotDataset.create(
                self.repo_id,
                int(round(fps)),
                lerobot_features(self.schema, self.use_videos),
                root=self.root,
                robot_type=self.schema.robot_type or None,
                use_videos=self.use_videos,
                **self._encoder_kwargs(),
            )
            fsync_path(self.root / INFO)
        self._saved_episodes = int(self.dataset.meta.total_episodes)
        return self.num_episodes

    def _check_features(self) -> None:
        info = json.loads((self.root / INFO).read_text())
        have, want = info["features"], lerobot_features(self.schema, bool(info.get("video_path")) and self.use_videos)
        for key, spec in want.items():
            got = have.get(key)
            if got is None or got["dtype"] != spec["dtype"] or tuple(got["shape"]) != tuple(spec["shape"]) or list(got.get("names") or []) != list(spec["names"]):
                raise StorageError(
                    f"{self.root}: feature {key!r} is {got} in the existing dataset but this robot gives {spec}; "
                    "record into a new data_store.base_path"
                )
        if abs(float(info["fps"]) - self.schema.fps) > 1e-9:
            raise StorageError(f"{self.root}: dataset fps is {info['fps']}, data_store.fps is {self.schema.fps}")

    @staticmethod
    def recover(root: Path) -> None:
        """Undo an interrupted save and remove scratch a killed recorder left (idempotent)."""
        journal = root / JOURNAL
        if (root / f"{JOURNAL}.tmp").exists():
            shutil.rmtree(root / f"{JOURNAL}.tmp")  # the save never started
        if (root / f"{JOURNAL}.done").exists():
            shutil.rmtree(root / f"{JOURNAL}.done")  # the save committed; only cleanup was left
        if journal.exists():
            manifest = json.loads((journal / "manifest.json").read_text())
            log.warning("rolling back the interrupted save of episode %s in %s", manifest["episode_index"], root)
            before = set(manifest["files"])
            for rel in sorted(_files(root) - before):
                (root / rel).unlink()
            for rel in REWRITTEN:
                saved = journal / "files" / rel
                if saved.is_file():
                    tmp = root / f"{rel}.restore"
                    shutil.copyfile(saved, tmp)
                    os.replace(tmp, root / rel)
                    fsync_path((root / rel).parent)
            os.replace(journal, root / f"{JOURNAL}.done")
            shutil.rmtree(root / f"{JOURNAL}.done")
        for path in list(root.iterdir()):
            if path.is_dir() and (path.name.startswith("tmp") or path.name == "images"):
                shutil.rmtree(path)  # an unsaved episode's frames or partial video

    # -- journal ----------------------------------------------------------------------------------

    def _journal_begin(self, index: int) -> None:
        tmp = self.root / f"{JOURNAL}.tmp"
        if tmp.exists():
            shutil.rmtree(tmp)
        (tmp / "files").mkdir(parents=True)
        for rel in REWRITTEN:
            src = self.root / rel
            if src.is_file():
                (tmp / "files" / rel).parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(src, tmp / "files" / rel)
        files = sorted(f for f in _files(self.root) if not _is_temporary(f))
        atomic_write_json(tmp / "manifest.json", {"episode_index": index, "files": files})
        for dirpath, _dirs, names in os.walk(tmp):
            for name in names:
                fsync_path(os.path.join(dirpath, name))
        os.replace(tmp, self.root / JOURNAL)
        fsync_path(self.root / JOSHUA_DIR)

    def _journal_commit(self) -> None:
        done = self.root / f"{JOURNAL}.done"
        os.replace(self.root / JOURNAL, done)
        fsync_path(self.root / JOSHUA_DIR)
        shutil.rmtree(done)

    # -- episodes ---------------------------------------------------------------------------------

    @property
    def num_episodes(self) -> int:
        return self._saved_episodes if self.dataset is None else int(self.dataset.meta.total_episodes)

    def begin_episode(self) -> int:
        from lerobot.datasets import LeRobotDataset

        if self.dataset is None:
            if not (self.root / INFO).is_file():
                raise RuntimeError("open() the writer first")
            # reopened here, not at the end of the last save: the next episode's first frames wait in
            # the session queue meanwhile, so the reopening is not part of the wait between episodes
            self.dataset = LeRobotDataset.resume(self.repo_id, root=self.root, **self._encoder_kwargs())
        if self.buffer is not None:
            raise RuntimeError(f"episode {self.buffer.episode_index} is still open; end or discard it first")
        self.buffer = EpisodeBuffer(self.num_episodes, self.schema.fps)
        return self.buffer.episode_index

    def add_frame(self, frame: Frame) -> None:
        if self.buffer is None:
            raise RuntimeError("add_frame outside an episode: call begin_episode() first")
        self.schema.check_frame(frame)
        self.buffer.append(frame)
        item: dict[str, Any] = {"observation.state": frame.state, "action": frame.action, "task": frame.task or "default"}
        for cam in self.schema.cameras:
            item[cam.key] = frame.images[cam.name]
        self.dataset.add_frame(item)

    def _streaming_dropped(self) -> int:
        encoder = getattr(self.dataset.writer, "_streaming_encoder", None)  # LeRobot counts, logs, does not raise
        return sum(getattr(encoder, "_dropped_frames", {}).values()) if encoder is not None else 0

    def end_episode(self) -> EpisodeInfo:
        if self.buffer is None:
            raise RuntimeError("end_episode without an open episode")
        start = time.perf_counter()
        index, length, tasks = self.buffer.episode_index, len(self.buffer), tuple(self.buffer.tasks)
        dropped = self._streaming_dropped()
        if dropped:
            self.encoder_dropped += dropped
            self.discard_episode()
            raise StorageError(
                f"episode {index} discarded: the video encoder fell behind and dropped {dropped} frame(s) "
                "(try data_store.video_codec: h264 or a lower camera resolution)"
            )
        before = _files(self.root)
        marks = [time.perf_counter()]
        try:
            self._journal_begin(index)
            marks.append(time.perf_counter())
            self.dataset.save_episode()
            marks.append(time.perf_counter())
            self.dataset.finalize()
            marks.append(time.perf_counter())
            new = sorted(f for f in _files(self.root) - before if not _is_temporary(f))
            for rel in [*new, *REWRITTEN]:
                if (self.root / rel).is_file():
                    fsync_path(self.root / rel)
            for folder in {str(Path(rel).parent) for rel in new}:
                fsync_path(self.root / folder)
            self._journal_commit()
        except Exception as err:
            self.buffer = None
            _disarm(self.dataset)
            self.dataset = None
            self.recover(self.root)
            detail = err.strerror if isinstance(err, OSError) and err.strerror else str(err)
            raise StorageError(
                f"episode {index} could not be saved to {self.root}: {detail}; "
                "earlier episodes are intact (rolled back to the last complete one)"
            ) from err
        self.buffer = None
        self._saved_episodes = index + 1
        self.dataset = None  # finalized; begin_episode reopens it with LeRobotDataset.resume
        marks.append(time.perf_counter())
        steps = ("journal", "save_episode", "finalize", "fsync+commit")
        log.debug("episode %d save: %s", index, ", ".join(f"{n} {b - a:.3f} s" for n, a, b in zip(steps, marks[:-1], marks[1:], strict=True)))
        return EpisodeInfo(index, length, tasks, tuple(new), time.perf_counter() - start)

    def discard_episode(self) -> None:
        if self.buffer is None:
            return
        if self.dataset is not None and self.dataset.has_pending_frames():
            self.dataset.clear_episode_buffer()
        elif self.dataset is not None:
            self.dataset.writer.cancel_pending_videos()
        self.buffer = None

    def close(self) -> None:
        self.discard_episode()
        if self.dataset is not None:
            self.dataset.finalize()
            self.dataset = None

    def upload_order(self, files: list[str]) -> list[str]:
        def rank(rel: str) -> tuple[int, str]:
            if rel == INFO:
                return (3, rel)  # info.json (total_episodes) last: it is what readers trust
            if rel.startswith("meta/episodes/"):
                return (2, rel)
            return (1 if rel.startswith("meta/") else 0, rel)

        return sorted(files, key=rank)

    @staticmethod
    def is_mutable(rel: str) -> bool:
        return rel in REWRITTEN

    @staticmethod
    def is_temporary(rel: str) -> bool:
        return _is_temporary(rel)

    # -- reading back -----------------------------------------------------------------------------

    @classmethod
    def read_episodes(cls, root: str | Path, repo_id: str | None = None) -> list[Episode]:
        from lerobot.datasets import LeRobotDataset

        root = Path(root)
        info = json.loads((root / INFO).read_text())
        dataset = LeRobotDataset(repo_id or f"local/{root.name}", root=root, video_backend=video_backend())
        camera_keys = [k for k, v in info["features"].items() if v["dtype"] in ("video", "image")]
        columns = dataset.hf_dataset.with_format(None)
        episodes = []
        for ep in range(dataset.meta.total_episodes):
            rows = [i for i, e in enumerate(columns["episode_index"]) if int(e) == ep]
            items = [dataset[i] for i in rows]
            images = {
                key.split(".")[-1]: np.stack(
                    [np.round(item[key].permute(1, 2, 0).numpy() * 255).astype(np.uint8) for item in items]
                )
                for key in camera_keys
            }
            episodes.append(
                Episode(
                    index=ep,
                    images=images,
                    state=np.stack([item["observation.state"].numpy() for item in items]).astype(np.float32),
                    action=np.stack([item["action"].numpy() for item in items]).astype(np.float32),
                    timestamp=np.array([float(item["timestamp"]) for item in items]),
                    task=[item["task"] for item in items],
                )
            )
        return episodes
