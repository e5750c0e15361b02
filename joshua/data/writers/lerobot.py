"""LEROBOT format: written by LeRobot itself (`LeRobotDataset.create/resume → add_frame →
save_episode → finalize`), v3.0 on disk, so `LeRobotDataset(repo_id, root=…)` and `lerobot-train`
read it as their own.

What we add is durability that holds for *stock* LeRobot, not only for our own reopening. LeRobot
rewrites `meta/info.json` and `meta/stats.json` in place (a kill leaves a 0-byte file), bumps
`total_episodes` before the episode's metadata row exists (a kill leaves `IndexError: Episode index
N out of range`), and streams Parquet straight to its final name (a kill leaves a footer-less file
that every reader trips on; huggingface/lerobot#3522). So LeRobot never writes into the dataset
here: each episode is recorded into a *stage* (`.joshua/stage/`, a LeRobot dataset of its own whose
`meta/` starts as a copy of the real one) and saved and finalized there. The finished files are then
published into the dataset one atomic rename at a time, in an order in which every intermediate
state is a valid dataset holding exactly the completed episodes:

    videos/…/file-N.mp4        new files; nothing refers to them yet
    data/…/file-N.parquet      new rows beyond total_frames: readers index by total_frames
    meta/tasks.parquet         a superset of the tasks (only if the episode added one)
    meta/episodes/…/file-N     a metadata row beyond total_episodes
    meta/stats.json            aggregate including the episode
    meta/info.json             total_episodes + 1: the commit

A journal (`.joshua/journal/`: the list of new files and copies of the metadata files being
replaced), durable before the first rename, lets `open()` (or `python -m joshua.data repair`)
finish the picture after a kill: before the commit it rolls the published files back, after it
only cleans up. Each episode gets its own data/video/metadata files (`file-NNN`).

Besides LeRobot's own columns, every frame keeps its capture time (`capture_time`, s since the
epoch: `timestamp` stays frame_index / fps, LeRobot's rule) and every episode's metadata row keeps
`joshua/max_frame_gap_s`, `joshua/frame_gap_exceeded`, `joshua/episode_info` (the robot's last
episode info, JSON) and `joshua/metadata` (the DataStore metadata block, JSON: operator, task, …).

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
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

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
from joshua.data.storage import JOSHUA_DIR, atomic_copy, atomic_write_json, ensure_identity, fsync_path

log = logging.getLogger(__name__)
os.environ.setdefault("SVT_LOG", "1")  # SVT-AV1 (LeRobot's default codec) prints its banner per video otherwise

INFO = "meta/info.json"
STATS = "meta/stats.json"
TASKS = "meta/tasks.parquet"
EPISODES_DIR = "meta/episodes"
REWRITTEN = (INFO, STATS, TASKS)  # replaced (never edited) by each save
STAGE = f"{JOSHUA_DIR}/stage"  # the episode being recorded: a LeRobot dataset of its own
CREATE = f"{JOSHUA_DIR}/create"  # where a new dataset's first info.json is made
JOURNAL = f"{JOSHUA_DIR}/journal"  # a save being published
ENCODER_QUEUE_SECONDS = 4.0  # frames buffered per camera before LeRobot's encoder drops one

# A per-frame column, not `observation.*`: LeRobot policies take every `observation.*` feature as an
# input, and the wall-clock time of a frame must not become one. Seconds since the episode's first
# frame was captured (the true time axis beside `timestamp`): relative, because LeRobot hands every
# float column to torch as float32, which cannot hold epoch seconds to better than a minute; the
# epoch time of the first frame is the episode's `joshua/capture_start`.
CAPTURE_TIME = "capture_time"
COL_CAPTURE_START = "joshua/capture_start"
COL_MAX_GAP = "joshua/max_frame_gap_s"
COL_GAP_EXCEEDED = "joshua/frame_gap_exceeded"
COL_INFO = "joshua/episode_info"
COL_METADATA = "joshua/metadata"
EPISODE_COLUMNS = (COL_CAPTURE_START, COL_MAX_GAP, COL_GAP_EXCEEDED, COL_INFO, COL_METADATA)

PUBLISH_HOOK: Callable[[Path, str], None] | None = None  # tests: called before each publishing step


def _step(root: Path, name: str) -> None:
    if PUBLISH_HOOK is not None:
        PUBLISH_HOOK(root, name)


def _publish_rank(rel: str) -> tuple[int, str]:
    """Publishing order (see the module docstring): what nothing refers to first, info.json last."""
    if rel == INFO:
        return (5, rel)
    if rel == STATS:
        return (4, rel)
    if rel.startswith(f"{EPISODES_DIR}/"):
        return (3, rel)
    if rel == TASKS:
        return (2, rel)
    if rel.startswith("data/"):
        return (1, rel)
    return (0, rel)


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
    if schema.env_state_names:
        features[ENV_STATE_KEY] = {"dtype": "float32", "shape": (len(schema.env_state_names),), "names": list(schema.env_state_names)}
    features[CAPTURE_TIME] = {"dtype": "float64", "shape": (1,), "names": None}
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
        self._saved_episodes = 0
        self._linked: dict[str, tuple[int, int]] = {}  # stage files that are the dataset's own (hard links)
        self._capture_time = True  # False for a dataset recorded before capture_time was kept
        self._columns = True  # False for a dataset whose episode metadata has no joshua/ columns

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
        skip_noop_embedding()
        if (self.root / INFO).is_file():
            self.recover(self.root)
            self._check_features()
        else:
            if self.root.exists():
                leftovers = [p for p in self.root.iterdir() if p.name != JOSHUA_DIR and not p.name.startswith("tmp")]
                if leftovers:
                    raise StorageError(
                        f"{self.root} exists and is not a LeRobot dataset (no {INFO}); "
                        "choose a new data_store.base_path or remove it"
                    )
            fps = self.schema.fps
            if abs(fps - round(fps)) > 1e-9:
                raise StorageError(f"data_store.fps = {fps}: LeRobot datasets need a whole number of frames per second")
            self._create()
        ensure_identity(self.root, self.root.name, self.format_name, self.repo_id)
        info = json.loads((self.root / INFO).read_text())
        self._saved_episodes = int(info["total_episodes"])
        self._capture_time = CAPTURE_TIME in info["features"]
        if not self._capture_time:
            log.warning("%s was recorded without %s; new episodes are recorded without it too", self.root, CAPTURE_TIME)
        self._columns = self._saved_episodes == 0 or COL_METADATA in _episode_columns(self.root)
        return self.num_episodes

    def _create(self) -> None:
        """A new dataset: LeRobot makes its info.json aside, which then appears in one rename."""
        from lerobot.datasets import LeRobotDataset

        scratch = self.root / CREATE
        if scratch.exists():
            shutil.rmtree(scratch)
        scratch.parent.mkdir(parents=True, exist_ok=True)
        dataset = LeRobotDataset.create(
            self.repo_id,
            int(round(self.schema.fps)),
            lerobot_features(self.schema, self.use_videos),
            root=scratch,
            robot_type=self.schema.robot_type or None,
            use_videos=self.use_videos,
            video_backend=video_backend(),
        )
        dataset.finalize()
        atomic_copy(scratch / INFO, self.root / INFO)
        shutil.rmtree(scratch)

    def _check_features(self) -> None:
        from lerobot.utils.constants import DEFAULT_FEATURES

        info = json.loads((self.root / INFO).read_text())
        have, want = info["features"], lerobot_features(self.schema, bool(info.get("video_path")) and self.use_videos)
        if CAPTURE_TIME not in have:
            want.pop(CAPTURE_TIME)
        for key, spec in want.items():
            got = have.get(key)
            if got is None or got["dtype"] != spec["dtype"] or tuple(got["shape"]) != tuple(spec["shape"]) or list(got.get("names") or []) != list(spec["names"] or []):
                raise StorageError(
                    f"{self.root}: feature {key!r} is {got} in the existing dataset but this robot gives {spec}; "
                    "record into a new data_store.base_path"
                )
        # LeRobot refuses a frame that lacks one of the dataset's features, but only at the first frame
        extra = sorted(set(have) - set(want) - set(DEFAULT_FEATURES))
        if extra:
            raise StorageError(
                f"{self.root}: the existing dataset has feature(s) {extra} that this robot does not give; "
                "record into a new data_store.base_path"
            )
        if abs(float(info["fps"]) - self.schema.fps) > 1e-9:
            raise StorageError(f"{self.root}: dataset fps is {info['fps']}, data_store.fps is {self.schema.fps}")

    @staticmethod
    def recover(root: Path) -> list[str]:
        """Finish or undo an interrupted save and remove a killed recorder's scratch (idempotent).

        Returns what it did, one line per action (empty when the dataset was clean)."""
        done: list[str] = []
        root = Path(root)
        journal = root / JOURNAL
        if (root / f"{JOURNAL}.tmp").exists():
            shutil.rmtree(root / f"{JOURNAL}.tmp")  # publishing never began
        if (root / f"{JOURNAL}.done").exists():
            shutil.rmtree(root / f"{JOURNAL}.done")  # the save was finished; only cleanup was left
        if journal.exists():
            manifest = json.loads((journal / "manifest.json").read_text())
            index = manifest["episode_index"]
            if "new" in manifest:
                total = json.loads((root / INFO).read_text())["total_episodes"]
                if total >= manifest["total_episodes"]:
                    done.append(f"episode {index}: its save had committed; cleaned up after it")
                else:
                    for rel in manifest["new"]:
                        if (root / rel).is_file():
                            (root / rel).unlink()
                    _restore(root, journal)
                    done.append(f"episode {index}: rolled back its interrupted save")
            else:  # a journal of the earlier in-place saves: the list of files before the save
                before = set(manifest["files"])
                for rel in sorted(_files(root) - before):
                    (root / rel).unlink()
                _restore(root, journal)
                done.append(f"episode {index}: rolled back its interrupted save")
            log.warning("%s: %s", root, done[-1])
            os.replace(journal, root / f"{JOURNAL}.done")
            fsync_path(root / JOSHUA_DIR)
            shutil.rmtree(root / f"{JOURNAL}.done")
        for scratch in (root / STAGE, root / CREATE):
            if scratch.exists():
                shutil.rmtree(scratch)
                done.append(f"removed {scratch.relative_to(root)} (an episode that was never saved)")
        for path in list(root.iterdir()):
            if path.is_dir() and (path.name.startswith("tmp") or path.name == "images"):
                shutil.rmtree(path)  # scratch of a recorder that let LeRobot write into the dataset itself
                done.append(f"removed {path.name}/ (scratch of an unsaved episode)")
        return done

    # -- the stage --------------------------------------------------------------------------------

    def _build_stage(self) -> Path:
        """A LeRobot dataset of its own whose meta/ is the real one's: copies of the files LeRobot
        replaces, hard links to the episode metadata it only reads (it writes each episode anew)."""
        stage = self.root / STAGE
        if stage.exists():
            shutil.rmtree(stage)
        (stage / "meta").mkdir(parents=True)
        for rel in REWRITTEN:
            if (self.root / rel).is_file():
                shutil.copyfile(self.root / rel, stage / rel)
        self._linked = {}
        episodes = self.root / EPISODES_DIR
        for path in sorted(episodes.glob("*/*.parquet")) if episodes.is_dir() else []:
            rel = path.relative_to(self.root).as_posix()
            (stage / rel).parent.mkdir(parents=True, exist_ok=True)
            try:
                os.link(path, stage / rel)
            except OSError:  # a file system without hard links
                shutil.copyfile(path, stage / rel)
            st = path.stat()
            self._linked[rel] = (st.st_size, st.st_mtime_ns)
        return stage

    def _staged_files(self, stage: Path) -> list[str]:
        """What the save made: new files plus the rewritten metadata, in publishing order."""
        for rel, sig in self._linked.items():
            st = (stage / rel).stat()
            if (st.st_size, st.st_mtime_ns) != sig:
                raise StorageError(f"LeRobot rewrote {rel}, which this writer expects it only to read")
        files = [rel for rel in _files(stage) if rel not in self._linked and not _is_temporary(rel)]
        return sorted(files, key=_publish_rank)

    def _publish(self, index: int, stage: Path, files: list[str]) -> None:
        """Move the staged episode into the dataset (see the module docstring for the order)."""
        new = [rel for rel in files if rel not in REWRITTEN]
        changed = [rel for rel in files if rel in REWRITTEN and not _same_file(stage / rel, self.root / rel)]
        for rel in files:
            fsync_path(stage / rel)
        _step(self.root, "journal")
        tmp = self.root / f"{JOURNAL}.tmp"
        if tmp.exists():
            shutil.rmtree(tmp)
        (tmp / "files" / "meta").mkdir(parents=True)
        for rel in changed:
            if (self.root / rel).is_file():
                shutil.copyfile(self.root / rel, tmp / "files" / rel)
                fsync_path(tmp / "files" / rel)
        atomic_write_json(tmp / "manifest.json", {"episode_index": index, "total_episodes": index + 1, "new": new})
        fsync_path(tmp / "files" / "meta")
        os.replace(tmp, self.root / JOURNAL)
        fsync_path(self.root / JOSHUA_DIR)
        for rel in sorted([*new, *changed], key=_publish_rank):
            _step(self.root, rel)
            target = self.root / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(stage / rel, target)
            fsync_path(target.parent)
        _step(self.root, "cleanup")
        done = self.root / f"{JOURNAL}.done"
        os.replace(self.root / JOURNAL, done)
        fsync_path(self.root / JOSHUA_DIR)
        shutil.rmtree(done)

    # -- episodes ---------------------------------------------------------------------------------

    @property
    def num_episodes(self) -> int:
        return self._saved_episodes

    def begin_episode(self) -> int:
        from lerobot.datasets import LeRobotDataset

        if not (self.root / INFO).is_file():
            raise RuntimeError("open() the writer first")
        if self.buffer is not None:
            raise RuntimeError(f"episode {self.buffer.episode_index} is still open; end or discard it first")
        # opened here, not at the end of the last save: the next episode's first frames wait in the
        # session queue meanwhile, so the opening is not part of the wait between episodes
        stage = self._build_stage()
        self.dataset = LeRobotDataset.resume(self.repo_id, root=stage, **self._encoder_kwargs())
        self.buffer = EpisodeBuffer(self.num_episodes, self.schema.fps)
        return self.buffer.episode_index

    def add_frame(self, frame: Frame) -> None:
        if self.buffer is None:
            raise RuntimeError("add_frame outside an episode: call begin_episode() first")
        self.schema.check_frame(frame)
        self.buffer.append(frame)
        item: dict[str, Any] = {"observation.state": frame.state, "action": frame.action, "task": frame.task or "default"}
        if self.schema.env_state_names:
            item[ENV_STATE_KEY] = frame.env_state
        if self._capture_time:
            item[CAPTURE_TIME] = np.array([frame.stamp - self.buffer.stamp[0]], dtype=np.float64)
        for cam in self.schema.cameras:
            item[cam.key] = frame.images[cam.name]
        self.dataset.add_frame(item)

    def _streaming_dropped(self) -> int:
        encoder = getattr(self.dataset.writer, "_streaming_encoder", None)  # LeRobot counts, logs, does not raise
        return sum(getattr(encoder, "_dropped_frames", {}).values()) if encoder is not None else 0

    def _episode_row(self, meta: EpisodeMeta) -> dict[str, Any]:
        """Our columns of the episode's metadata row (fixed names and types: every episode's file has the
        same schema, which LeRobot's reader needs to concatenate them)."""
        if not self._columns:
            return {}
        return {
            COL_CAPTURE_START: float(self.buffer.stamp[0]) if self.buffer is not None and len(self.buffer) else 0.0,
            COL_MAX_GAP: float(meta.max_frame_gap_s),
            COL_GAP_EXCEEDED: bool(meta.frame_gap_exceeded),
            COL_INFO: json.dumps(meta.info, sort_keys=True),
            COL_METADATA: json.dumps(dict(self.config.metadata), sort_keys=True),
        }

    def end_episode(self, meta: EpisodeMeta | None = None) -> EpisodeInfo:
        if self.buffer is None:
            raise RuntimeError("end_episode without an open episode")
        meta = meta or EpisodeMeta(max_frame_gap_s=self.buffer.max_frame_gap())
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
        stage = self.root / STAGE
        marks = [time.perf_counter()]
        try:
            row = self._episode_row(meta)
            meta_store = self.dataset.meta
            lerobot_save = meta_store.save_episode

            def save_with_columns(episode_index, episode_length, episode_tasks, episode_stats, episode_metadata):
                return lerobot_save(episode_index, episode_length, episode_tasks, episode_stats, {**episode_metadata, **row})

            meta_store.save_episode = save_with_columns  # this instance only: it is thrown away after the save
            self.dataset.save_episode()
            marks.append(time.perf_counter())
            self.dataset.finalize()
            marks.append(time.perf_counter())
            files = self._staged_files(stage)
            self._publish(index, stage, files)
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
        marks.append(time.perf_counter())
        self.buffer = None
        self._saved_episodes = index + 1
        self.dataset = None  # finalized; begin_episode opens the next stage
        shutil.rmtree(stage, ignore_errors=True)
        steps = ("save_episode", "finalize", "publish")
        log.debug("episode %d save: %s", index, ", ".join(f"{n} {b - a:.3f} s" for n, a, b in zip(steps, marks[:-1], marks[1:], strict=True)))
        published = tuple(rel for rel in files if rel not in REWRITTEN) + tuple(rel for rel in files if rel in REWRITTEN)
        return EpisodeInfo(index, length, tasks, published, time.perf_counter() - start, meta)

    def discard_episode(self) -> None:
        if self.buffer is None:
            return
        if self.dataset is not None:
            with contextlib.suppress(Exception):
                if self.dataset.has_pending_frames():
                    self.dataset.clear_episode_buffer()
                else:
                    self.dataset.writer.cancel_pending_videos()
            with contextlib.suppress(Exception):
                self.dataset.finalize()  # nothing is buffered: closes the encoder threads, writes nothing
            self.dataset = None
        shutil.rmtree(self.root / STAGE, ignore_errors=True)
        self.buffer = None

    def close(self) -> None:
        self.discard_episode()
        if self.dataset is not None:
            self.dataset.finalize()
            self.dataset = None
        shutil.rmtree(self.root / STAGE, ignore_errors=True)

    @staticmethod
    def upload_order(files: list[str]) -> list[str]:
        return sorted(files, key=_publish_rank)  # the remote copy goes through the same valid states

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
        episode_of = [int(e) for e in columns["episode_index"]]
        capture = columns[CAPTURE_TIME] if CAPTURE_TIME in info["features"] else None
        has_env_state = ENV_STATE_KEY in info["features"]
        starts = {row["index"]: row.get("capture_start") or 0.0 for row in cls.read_episode_meta(root)}
        episodes = []
        for ep in range(dataset.meta.total_episodes):
            rows = [i for i, e in enumerate(episode_of) if e == ep]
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
                    capture_time=None
                    if capture is None
                    else starts[ep] + np.array([float(np.ravel(capture[i])[0]) for i in rows]),
                    env_state=np.stack([item[ENV_STATE_KEY].numpy() for item in items]).astype(np.float32)
                    if has_env_state
                    else None,
                )
            )
        return episodes

    @staticmethod
    def read_episode_meta(root: str | Path) -> list[dict[str, Any]]:
        """Per episode: index, length, max_frame_gap_s, frame_gap_exceeded, info, success, metadata."""
        import pyarrow.parquet as pq

        root = Path(root)
        total = json.loads((root / INFO).read_text())["total_episodes"]
        rows: dict[int, dict[str, Any]] = {}
        for path in sorted((root / EPISODES_DIR).glob("*/*.parquet")):
            names = [n for n in pq.read_schema(path).names if n in ("episode_index", "length", *EPISODE_COLUMNS)]
            for row in pq.read_table(path, columns=names).to_pylist():
                rows[int(row["episode_index"])] = row
        out = []
        for index in range(total):
            row = rows[index]
            info = json.loads(row.get(COL_INFO) or "{}")
            out.append(
                {
                    "index": index,
                    "length": int(row["length"]),
                    "capture_start": row.get(COL_CAPTURE_START),
                    "max_frame_gap_s": row.get(COL_MAX_GAP),
                    "frame_gap_exceeded": row.get(COL_GAP_EXCEEDED),
                    "info": info,
                    "success": info.get("success") if isinstance(info.get("success"), bool) else None,
                    "metadata": json.loads(row.get(COL_METADATA) or "{}"),
                }
            )
        return out


def _episode_columns(root: Path) -> list[str]:
    """Column names of the dataset's last episode-metadata file."""
    import pyarrow.parquet as pq

    files = sorted((root / EPISODES_DIR).glob("*/*.parquet"))
    return pq.read_schema(files[-1]).names if files else []


def _same_file(a: Path, b: Path) -> bool:
    return b.is_file() and a.stat().st_size == b.stat().st_size and a.read_bytes() == b.read_bytes()


def _restore(root: Path, journal: Path) -> None:
    """Put back the metadata files a journal kept copies of."""
    for rel in REWRITTEN:
        saved = journal / "files" / rel
        if saved.is_file():
            atomic_copy(saved, root / rel)
