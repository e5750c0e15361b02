"""One episode buffer and the interface every dataset writer implements.

The recorder hands `Frame`s to an `EpisodeWriter`; the writer streams the heavy parts (images) to
disk or to a video encoder as they arrive, keeps the low-dimensional columns in an `EpisodeBuffer`,
and on `end_episode` makes the episode durable (files closed, fsynced, metadata consistent) before
it returns. Everything here is plain Python and numpy: no ROS, so writers are tested on their own.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from joshua.proto import joshua_pb2

DEFAULT_FPS = 30.0
ENV_STATE_KEY = "observation.environment_state"  # LeRobot's key for world state (ACT and diffusion read it)


class StorageError(RuntimeError):
    """Data could not be written (unwritable path, full disk, failed upload); the message says where."""


@dataclass(frozen=True)
class CameraSpec:
    name: str
    height: int
    width: int
    channels: int = 3

    @property
    def key(self) -> str:
        return f"observation.images.{self.name}"

    @property
    def shape(self) -> tuple[int, int, int]:
        return (self.height, self.width, self.channels)


@dataclass(frozen=True)
class DatasetSchema:
    """What one frame holds: the cameras, the state names, the action names and the environment
    state names (none: frames carry no environment state), at `fps`."""

    fps: float
    cameras: tuple[CameraSpec, ...]
    state_names: tuple[str, ...]
    action_names: tuple[str, ...]
    robot_type: str = ""
    env_state_names: tuple[str, ...] = ()

    @classmethod
    def from_config(cls, config: joshua_pb2.SystemConfig) -> DatasetSchema:
        robot, store = config.robot, config.ai.data_store
        joints = tuple(j.name for j in robot.joints)
        cameras = tuple(
            CameraSpec(c.name, int(c.height), int(c.width), 1 if c.encoding in ("mono8",) else 3)
            for c in robot.cameras
        )
        return cls(
            fps=store.fps or DEFAULT_FPS,
            cameras=cameras,
            state_names=joints,
            action_names=joints,
            robot_type=store.metadata.get("robot_type", "") or robot.name,
            env_state_names=tuple(name for source in store.environment_state for name in source.names),
        )

    def to_dict(self) -> dict:
        data = {
            "fps": self.fps,
            "robot_type": self.robot_type,
            "cameras": [{"name": c.name, "height": c.height, "width": c.width, "channels": c.channels} for c in self.cameras],
            "state_names": list(self.state_names),
            "action_names": list(self.action_names),
        }
        # only when there is one: a dataset without environment state keeps the info.json it always had
        if self.env_state_names:
            data["env_state_names"] = list(self.env_state_names)
        return data

    @classmethod
    def from_dict(cls, data: dict) -> DatasetSchema:
        return cls(
            fps=float(data["fps"]),
            cameras=tuple(CameraSpec(c["name"], c["height"], c["width"], c.get("channels", 3)) for c in data["cameras"]),
            state_names=tuple(data["state_names"]),
            action_names=tuple(data["action_names"]),
            robot_type=data.get("robot_type", ""),
            env_state_names=tuple(data.get("env_state_names", ())),
        )

    def check_frame(self, frame: Frame) -> None:
        """Raise ValueError naming the first part of `frame` that does not fit this schema."""
        for cam in self.cameras:
            image = frame.images.get(cam.name)
            if image is None:
                raise ValueError(f"frame has no image for camera {cam.name!r} (has {sorted(frame.images)})")
            if image.dtype != np.uint8 or image.shape != cam.shape:
                raise ValueError(
                    f"camera {cam.name!r}: image {image.dtype}{tuple(image.shape)} does not match uint8{cam.shape}"
                )
        if frame.state.shape != (len(self.state_names),):
            raise ValueError(f"observation.state has shape {frame.state.shape}, expected ({len(self.state_names)},)")
        if frame.action.shape != (len(self.action_names),):
            raise ValueError(f"action has shape {frame.action.shape}, expected ({len(self.action_names)},)")
        if not self.env_state_names:
            if frame.env_state is not None:
                raise ValueError(
                    f"frame has {ENV_STATE_KEY} of shape {frame.env_state.shape}, but the dataset records none "
                    "(data_store.environment_state is empty)"
                )
        elif frame.env_state is None:
            raise ValueError(f"frame has no {ENV_STATE_KEY} (expected {len(self.env_state_names)} values: {list(self.env_state_names)})")
        elif frame.env_state.shape != (len(self.env_state_names),):
            raise ValueError(f"{ENV_STATE_KEY} has shape {frame.env_state.shape}, expected ({len(self.env_state_names)},)")


@dataclass
class Frame:
    """One synchronised sample: camera images (HxWxC uint8), joint state, commanded action, task,
    and the environment state (world state such as object poses) when the dataset records one."""

    images: dict[str, np.ndarray]
    state: np.ndarray
    action: np.ndarray
    task: str = ""
    stamp: float = field(default_factory=time.time)  # capture time (s since the epoch)
    env_state: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.state = np.asarray(self.state, dtype=np.float32)
        self.action = np.asarray(self.action, dtype=np.float32)
        if self.env_state is not None:
            self.env_state = np.asarray(self.env_state, dtype=np.float32)


@dataclass
class EpisodeBuffer:
    """The low-dimensional columns of the episode being recorded (images go straight to the writer)."""

    episode_index: int
    fps: float
    frame_index: list[int] = field(default_factory=list)
    timestamp: list[float] = field(default_factory=list)
    stamp: list[float] = field(default_factory=list)
    state: list[np.ndarray] = field(default_factory=list)
    action: list[np.ndarray] = field(default_factory=list)
    env_state: list[np.ndarray] = field(default_factory=list)  # empty when the dataset records none
    task: list[str] = field(default_factory=list)
    started: float = field(default_factory=time.monotonic)

    def __len__(self) -> int:
        return len(self.frame_index)

    def append(self, frame: Frame) -> int:
        """Add the frame's columns; returns its frame index. Timestamps are frame_index / fps (LeRobot's rule)."""
        index = len(self.frame_index)
        self.frame_index.append(index)
        self.timestamp.append(index / self.fps)
        self.stamp.append(float(frame.stamp))
        self.state.append(frame.state)
        self.action.append(frame.action)
        if frame.env_state is not None:
            self.env_state.append(frame.env_state)
        self.task.append(frame.task)
        return index

    @property
    def tasks(self) -> list[str]:
        return sorted(set(self.task))

    def max_frame_gap(self) -> float:
        """Largest capture-time step between two consecutive frames (s); 1/fps when nothing was lost."""
        if len(self.stamp) < 2:
            return 0.0
        return float(np.max(np.diff(np.asarray(self.stamp, dtype=np.float64))))


@dataclass(frozen=True)
class EpisodeMeta:
    """What is stored with an episode besides its frames (LeRobot: meta/episodes columns; the other
    formats: the episode's completion marker)."""

    max_frame_gap_s: float = 0.0  # largest capture-time gap between two consecutive frames
    frame_gap_exceeded: bool = False  # over data_store.max_frame_gap_s (kept because frame_gap_policy is "mark")
    info: dict = field(default_factory=dict)  # the robot's last episode info (data_store.episode_info_topic)

    @property
    def success(self) -> bool | None:
        value = self.info.get("success")
        return value if isinstance(value, bool) else None


@dataclass(frozen=True)
class EpisodeInfo:
    """A saved episode: where it is, how long, and which files (relative to the dataset root) hold it."""

    index: int
    length: int
    tasks: tuple[str, ...]
    files: tuple[str, ...]
    save_seconds: float = 0.0
    meta: EpisodeMeta = field(default_factory=EpisodeMeta)


@dataclass
class Episode:
    """An episode read back from disk (for tests, inspection and conversion)."""

    index: int
    images: dict[str, np.ndarray]  # camera -> (T, H, W, C) uint8
    state: np.ndarray  # (T, S) float32
    action: np.ndarray  # (T, A) float32
    timestamp: np.ndarray  # (T,) float
    task: list[str]
    capture_time: np.ndarray | None = None  # (T,) s since the epoch; None for a dataset recorded without it
    env_state: np.ndarray | None = None  # (T, E) float32; None for a dataset without environment state

    def __len__(self) -> int:
        return len(self.timestamp)


class EpisodeWriter(ABC):
    """Write numbered episodes of `Frame`s into one dataset at `root`.

    Life cycle: `open()` (create or reopen; recovers what a crash left) → repeated
    `begin_episode()` / `add_frame()`… / `end_episode()` or `discard_episode()` → `close()`.
    `end_episode` returns only once the episode is durable on disk.
    """

    format_name = ""

    def __init__(self, root: str | Path, schema: DatasetSchema, config: joshua_pb2.DataStoreConfig):
        self.root = Path(root)
        self.schema = schema
        self.config = config
        self.buffer: EpisodeBuffer | None = None

    @abstractmethod
    def open(self) -> int:
        """Create or reopen the dataset; returns the index the next episode will get."""

    @abstractmethod
    def begin_episode(self) -> int:
        """Start a new episode; returns its index."""

    @abstractmethod
    def add_frame(self, frame: Frame) -> None:
        """Append one frame to the current episode."""

    @abstractmethod
    def end_episode(self, meta: EpisodeMeta | None = None) -> EpisodeInfo:
        """Save the current episode (with `meta`) durably and return what was written."""

    @abstractmethod
    def discard_episode(self) -> None:
        """Drop the current episode; nothing of it stays on disk."""

    @abstractmethod
    def close(self) -> None:
        """Release files and workers; an episode still open is discarded."""

    @property
    def recording(self) -> bool:
        return self.buffer is not None

    @property
    @abstractmethod
    def num_episodes(self) -> int:
        """Completed episodes in the dataset."""

    def upload_order(self, files: list[str]) -> list[str]:
        """Order in which to upload `files` so that the files that mark completeness go last."""
        return sorted(files)

    @classmethod
    @abstractmethod
    def read_episodes(cls, root: str | Path) -> list[Episode]:
        """Load every completed episode back (images decoded)."""
