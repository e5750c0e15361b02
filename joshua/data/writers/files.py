"""Shared machinery of the one-file-per-episode formats (Hugging Face Arrow, Parquet, CSV, JSONL).

On disk (`root` = data_store.base_path):

    info.json                               format, schema (cameras, joint names, fps), metadata
    data/episode_000007.<ext>               one table per episode, one row per frame
    images/<camera>/episode_000007/frame_000012.png   CSV / JSONL only (their rows hold the path)
    meta/episodes/episode_000007.json       the completion marker, written last
    .staging/episode_000007/                the episode being recorded

Arrow and Parquet embed each image as PNG bytes (lossless, `{"bytes", "path"}` like
`datasets.Image`); CSV and JSONL cannot hold binary data, so images are PNG files beside them.

An episode is complete exactly when its marker exists. `end_episode` closes and fsyncs the staged
files, renames them into place and then writes the marker atomically, so a crash at any moment
leaves either a complete episode or one that `open()` removes; nothing half-written is ever
taken as complete, and the next index continues after the last marker.
"""

from __future__ import annotations

import io
import json
import logging
import os
import shutil
import time
from abc import abstractmethod
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from joshua.data.episodes import (
    ENV_STATE_KEY,
    DatasetSchema,
    Episode,
    EpisodeBuffer,
    EpisodeInfo,
    EpisodeMeta,
    EpisodeWriter,
    Frame,
    StorageError,
)
from joshua.data.storage import JOSHUA_DIR, atomic_write_json, ensure_identity, fsync_path, fsync_tree

log = logging.getLogger(__name__)

INFO_FILE = "info.json"
MARKER_DIR = "meta/episodes"
STAGING_DIR = ".staging"
LAYOUT_VERSION = "joshua-episodes/1"


def encode_png(image: np.ndarray, compress_level: int = 1) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(image[..., 0] if image.shape[-1] == 1 else image).save(buf, format="PNG", compress_level=compress_level)
    return buf.getvalue()


def decode_png(data: bytes | str | Path) -> np.ndarray:
    source = io.BytesIO(data) if isinstance(data, bytes) else data
    with Image.open(source) as img:
        array = np.asarray(img)
    return array[..., None] if array.ndim == 2 else array


def episode_name(index: int) -> str:
    return f"episode_{index:06d}"


class FileEpisodeWriter(EpisodeWriter):
    """Base of the per-episode table writers; subclasses say how rows become a file."""

    extension = ""
    images_as_files = False  # True: PNG files referenced by path (CSV, JSONL); False: PNG bytes in the table

    def __init__(self, root, schema, config):
        super().__init__(root, schema, config)
        self._pool: ThreadPoolExecutor | None = None
        self._pending: deque[tuple[dict[str, Any], dict[str, Future]]] = deque()
        self._completed: list[int] = []
        self._table = None
        self._staging: Path | None = None

    # -- subclass hooks ---------------------------------------------------------------------------

    @abstractmethod
    def _open_table(self, path: Path) -> Any:
        """Open the staged table file for writing; returns the handle `_write_row` uses."""

    @abstractmethod
    def _write_row(self, table: Any, row: dict[str, Any]) -> None: ...

    @abstractmethod
    def _close_table(self, table: Any) -> None: ...

    @classmethod
    @abstractmethod
    def _read_rows(cls, path: Path, schema: DatasetSchema) -> list[dict[str, Any]]:
        """Rows as dicts: state/action as float32 arrays, images as PNG bytes or a path."""

    # -- layout -----------------------------------------------------------------------------------

    def data_rel(self, index: int) -> str:
        return f"data/{episode_name(index)}.{self.extension}"

    def image_rel(self, camera: str, index: int, frame: int | None = None) -> str:
        folder = f"images/{camera}/{episode_name(index)}"
        return folder if frame is None else f"{folder}/frame_{frame:06d}.png"

    @staticmethod
    def marker_rel(index: int) -> str:
        return f"{MARKER_DIR}/{episode_name(index)}.json"

    # -- life cycle -------------------------------------------------------------------------------

    def open(self) -> int:
        info_path = self.root / INFO_FILE
        if info_path.is_file():
            info = json.loads(info_path.read_text())
            if info.get("format") != self.format_name:
                raise StorageError(
                    f"{self.root} holds a {info.get('format')!r} dataset; data_store.format is {self.format_name!r}"
                )
            existing = DatasetSchema.from_dict(info["schema"])
            if existing.to_dict() != self.schema.to_dict():
                raise StorageError(
                    f"{self.root}: the dataset was recorded with schema {existing.to_dict()}, "
                    f"but this robot gives {self.schema.to_dict()}; record into a new base_path"
                )
        else:
            if self.root.exists() and any(p.name not in (STAGING_DIR, JOSHUA_DIR) for p in self.root.iterdir()):
                raise StorageError(f"{self.root} exists, is not empty and has no {INFO_FILE}; refusing to write into it")
            atomic_write_json(
                info_path,
                {
                    "format": self.format_name,
                    "layout": LAYOUT_VERSION,
                    "schema": self.schema.to_dict(),
                    "metadata": dict(self.config.metadata),
                    "images": "png files (path column)" if self.images_as_files else "png bytes ({bytes, path})",
                },
            )
        self._recover()
        ensure_identity(self.root, self.root.name, self.format_name)
        self._completed = self.completed_indices(self.root)
        self._pool = ThreadPoolExecutor(max_workers=max(2, len(self.schema.cameras)), thread_name_prefix="png")
        return self.next_index

    def _recover(self) -> None:
        """Remove what a crash left behind: the staged episode and files with no marker."""
        staging = self.root / STAGING_DIR
        if staging.exists():
            log.warning("removing an unfinished episode left in %s (the recorder was stopped mid-episode)", staging)
            shutil.rmtree(staging)
        done = set(self.completed_indices(self.root))
        data = self.root / "data"
        for path in sorted(data.glob(f"episode_*.{self.extension}")) if data.is_dir() else []:
            index = int(path.stem.split("_")[1])
            if index not in done:
                log.warning("removing %s: its episode never completed", path)
                path.unlink()
        images = self.root / "images"
        for folder in sorted(images.glob("*/episode_*")) if images.is_dir() else []:
            if int(folder.name.split("_")[1]) not in done:
                shutil.rmtree(folder)

    @staticmethod
    def completed_indices(root: str | Path) -> list[int]:
        markers = Path(root) / MARKER_DIR
        if not markers.is_dir():
            return []
        return sorted(int(p.stem.split("_")[1]) for p in markers.glob("episode_*.json"))

    @property
    def next_index(self) -> int:
        return self._completed[-1] + 1 if self._completed else 0

    @property
    def num_episodes(self) -> int:
        return len(self._completed)

    def begin_episode(self) -> int:
        if self.buffer is not None:
            raise RuntimeError(f"episode {self.buffer.episode_index} is still open; end or discard it first")
        index = self.next_index
        self._staging = self.root / STAGING_DIR / episode_name(index)
        if self._staging.exists():
            shutil.rmtree(self._staging)
        try:
            self._staging.mkdir(parents=True)
            if self.images_as_files:
                for cam in self.schema.cameras:
                    (self._staging / self.image_rel(cam.name, index)).mkdir(parents=True)
            (self._staging / "data").mkdir()
            self._table = self._open_table(self._staging / self.data_rel(index))
        except OSError as err:
            raise StorageError(f"cannot start episode {index} in {self._staging}: {err}") from err
        self.buffer = EpisodeBuffer(index, self.schema.fps)
        return index

    def _row(self, frame: Frame, frame_index: int) -> dict[str, Any]:
        assert self.buffer is not None
        row = {
            "episode_index": self.buffer.episode_index,
            "frame_index": frame_index,
            "timestamp": self.buffer.timestamp[frame_index],
            "stamp": self.buffer.stamp[frame_index],
            "task": frame.task,
            "observation.state": frame.state,
            "action": frame.action,
        }
        if self.schema.env_state_names:
            row[ENV_STATE_KEY] = frame.env_state
        return row

    def add_frame(self, frame: Frame) -> None:
        if self.buffer is None or self._pool is None:
            raise RuntimeError("add_frame outside an episode: call begin_episode() first")
        self.schema.check_frame(frame)
        frame_index = self.buffer.append(frame)
        row = self._row(frame, frame_index)
        futures: dict[str, Future] = {}
        for cam in self.schema.cameras:
            image = frame.images[cam.name]
            if self.images_as_files:
                rel = self.image_rel(cam.name, self.buffer.episode_index, frame_index)
                futures[cam.key] = self._pool.submit(self._write_png, self._staging / rel, image)
                row[cam.key] = rel
            else:
                futures[cam.key] = self._pool.submit(encode_png, image)
        self._pending.append((row, futures))
        self._drain(block=False)

    @staticmethod
    def _write_png(path: Path, image: np.ndarray) -> None:
        path.write_bytes(encode_png(image))

    def _drain(self, block: bool) -> None:
        """Write rows whose images are encoded, in frame order."""
        while self._pending:
            row, futures = self._pending[0]
            if not block and not all(f.done() for f in futures.values()):
                return
            self._pending.popleft()
            for key, future in futures.items():
                result = future.result()  # re-raises an encode/write error here
                if not self.images_as_files:
                    row[key] = {"bytes": result, "path": None}
            self._write_row(self._table, row)

    def end_episode(self, meta: EpisodeMeta | None = None) -> EpisodeInfo:
        if self.buffer is None or self._staging is None:
            raise RuntimeError("end_episode without an open episode")
        meta = meta or EpisodeMeta(max_frame_gap_s=self.buffer.max_frame_gap())
        start = time.perf_counter()
        index, buffer = self.buffer.episode_index, self.buffer
        try:
            self._drain(block=True)
            self._close_table(self._table)
            self._table = None
            fsync_tree(self._staging)
            files = self._move_into_place(index)
            atomic_write_json(
                self.root / self.marker_rel(index),
                {
                    "episode_index": index,
                    "length": len(buffer),
                    "tasks": buffer.tasks,
                    "files": files,
                    "saved_at": time.time(),
                    "max_frame_gap_s": meta.max_frame_gap_s,
                    "frame_gap_exceeded": meta.frame_gap_exceeded,
                    "info": meta.info,
                    "success": meta.success,
                    "metadata": dict(self.config.metadata),
                },
            )
        except OSError as err:
            self.discard_episode()
            raise StorageError(
                f"episode {index} could not be saved to {self.root}: {err.strerror or err}; "
                f"earlier episodes ({self.num_episodes}) are intact"
            ) from err
        self.buffer, self._staging = None, None
        self._completed.append(index)
        shutil.rmtree(self.root / STAGING_DIR, ignore_errors=True)
        return EpisodeInfo(
            index, len(buffer), tuple(buffer.tasks), tuple(files + [self.marker_rel(index)]), time.perf_counter() - start, meta
        )

    def _move_into_place(self, index: int) -> list[str]:
        assert self._staging is not None
        moves = [self.data_rel(index)]
        if self.images_as_files:
            moves += [self.image_rel(cam.name, index) for cam in self.schema.cameras]
        for rel in moves:
            target = self.root / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(self._staging / rel, target)
            fsync_path(target.parent)
        return moves

    def discard_episode(self) -> None:
        if self.buffer is None:
            return
        for _row, futures in self._pending:
            for future in futures.values():
                future.cancel()
        for _row, futures in self._pending:
            for future in futures.values():
                if not future.cancelled():
                    future.exception()
        self._pending.clear()
        if self._table is not None:
            try:
                self._close_table(self._table)
            except Exception:  # a half-written table is thrown away anyway
                log.debug("closing a discarded table failed", exc_info=True)
            self._table = None
        shutil.rmtree(self.root / STAGING_DIR, ignore_errors=True)
        self.buffer, self._staging = None, None

    def close(self) -> None:
        self.discard_episode()
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def upload_order(self, files: list[str]) -> list[str]:
        # markers after the data they vouch for; info.json first so a reader knows the schema
        return sorted(files, key=lambda rel: (rel.startswith(MARKER_DIR), rel != INFO_FILE, rel))

    # -- reading back -----------------------------------------------------------------------------

    @classmethod
    def read_episodes(cls, root: str | Path) -> list[Episode]:
        root = Path(root)
        info = json.loads((root / INFO_FILE).read_text())
        schema = DatasetSchema.from_dict(info["schema"])
        episodes = []
        for index in cls.completed_indices(root):
            rows = cls._read_rows(root / f"data/{episode_name(index)}.{cls.extension}", schema)
            images = {}
            for cam in schema.cameras:
                decoded = []
                for row in rows:
                    value = row[cam.key]
                    if isinstance(value, dict):
                        value = value["bytes"]
                    decoded.append(decode_png(value if isinstance(value, bytes) else root / value))
                images[cam.name] = np.stack(decoded) if decoded else np.zeros((0, *cam.shape), np.uint8)
            episodes.append(
                Episode(
                    index=index,
                    images=images,
                    state=np.stack([r["observation.state"] for r in rows]).astype(np.float32),
                    action=np.stack([r["action"] for r in rows]).astype(np.float32),
                    timestamp=np.array([r["timestamp"] for r in rows], dtype=np.float64),
                    task=[r["task"] for r in rows],
                    capture_time=np.array([r["stamp"] for r in rows], dtype=np.float64),
                    env_state=np.stack([r[ENV_STATE_KEY] for r in rows]).astype(np.float32)
                    if schema.env_state_names
                    else None,
                )
            )
        return episodes

    @classmethod
    def read_episode_meta(cls, root: str | Path) -> list[dict[str, Any]]:
        """Per episode: index, length, max_frame_gap_s, frame_gap_exceeded, info, success, metadata."""
        out = []
        for index in cls.completed_indices(root):
            marker = json.loads((Path(root) / cls.marker_rel(index)).read_text())
            out.append(
                {
                    "index": index,
                    "length": marker["length"],
                    "max_frame_gap_s": marker.get("max_frame_gap_s"),
                    "frame_gap_exceeded": marker.get("frame_gap_exceeded"),
                    "info": marker.get("info", {}),
                    "success": marker.get("success"),
                    "metadata": marker.get("metadata", {}),
                }
            )
        return out
