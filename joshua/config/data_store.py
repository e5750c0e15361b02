"""Defaults and checks for `ai.data_store` in DATA_COLLECTION runs (called from `joshua.config.finalize`).

Config checks live in `joshua.config` (beside training's), below the writers and the recorder that
read these settings; every error names the field and what is allowed.
"""

from __future__ import annotations

import math
import re

from joshua.config.errors import ConfigError
from joshua.proto import joshua_pb2

DataStoreConfig = joshua_pb2.DataStoreConfig
DEFAULT_CONTROL_TOPIC = "/recorder/control"
DEFAULT_MAX_INPUT_AGE_MS = 250.0
DEFAULT_UPLOAD_RETRIES = 5
DEFAULT_RESET_TIMEOUT_S = 10.0
DEFAULT_FRAME_GAP_POLICY = "mark"
DEFAULT_ON_INTERRUPT = "discard"
FRAME_GAP_POLICIES = ("mark", "discard")
ON_INTERRUPT = ("discard", "save")
TELEOPS = ("", "scripted", "keyboard", "ee_keyboard", "gamepad", "expert")  # joshua/ros/teleop.py builds each
VIDEO_CODECS = ("", "libsvtav1", "h264", "hevc", "libaom-av1", "auto")
CLOUD_URL = re.compile(r"^[a-z][a-z0-9+.-]*://.+")
# environment_state message types → how many values each holds (None: as many as its names)
ENVIRONMENT_STATE_TYPES = {"std_msgs/Float64MultiArray": None, "geometry_msgs/PointStamped": 3}


def apply_data_store_defaults(config: joshua_pb2.SystemConfig) -> None:
    store = config.ai.data_store
    if store.fps == 0:
        cams = [c.fps for c in config.robot.cameras if c.fps > 0]
        store.fps = max(cams) if cams else 30.0
    if store.format == DataStoreConfig.FORMAT_UNSPECIFIED:
        store.format = DataStoreConfig.LEROBOT
    if store.storage.type == DataStoreConfig.Storage.TYPE_UNSPECIFIED:
        store.storage.type = DataStoreConfig.Storage.LOCAL
    if not store.control_topic:
        store.control_topic = DEFAULT_CONTROL_TOPIC
    if store.max_input_age_ms == 0:
        store.max_input_age_ms = DEFAULT_MAX_INPUT_AGE_MS
    if store.upload_retries == 0:
        store.upload_retries = DEFAULT_UPLOAD_RETRIES
    if not store.repo_id and store.format == DataStoreConfig.LEROBOT:
        store.repo_id = f"local/{dataset_name(store)}"
    if store.storage.type == DataStoreConfig.Storage.CLOUD and store.storage.url.endswith("/"):
        # a bucket/prefix ending in "/" holds many datasets: each gets a folder named after its own
        # name, so two datasets recorded with the same storage settings never share one remote prefix
        store.storage.url += dataset_name(store)
    if not store.frame_gap_policy:
        store.frame_gap_policy = DEFAULT_FRAME_GAP_POLICY
    if not store.on_interrupt:
        store.on_interrupt = DEFAULT_ON_INTERRUPT
    if store.reset_service and store.reset_timeout_s == 0:
        store.reset_timeout_s = DEFAULT_RESET_TIMEOUT_S


def dataset_name(store: joshua_pb2.DataStoreConfig) -> str:
    """A dataset's name: the last folder of its base_path (what the default repo_id and remote prefix use)."""
    return store.base_path.rstrip("/").rsplit("/", 1)[-1] or "dataset"


def _require(ok: bool, message: str) -> None:
    if not ok:
        raise ConfigError(message)


def validate_data_store(config: joshua_pb2.SystemConfig) -> None:
    store = config.ai.data_store
    p = "ai.data_store"
    _require(bool(store.base_path), f"{p}.base_path is required (the local folder the dataset is written to)")
    formats = [n for n in DataStoreConfig.Format.keys() if n != "FORMAT_UNSPECIFIED"]  # noqa: SIM118 - proto enum
    _require(
        store.format in [DataStoreConfig.Format.Value(n) for n in formats],
        f"{p}.format {store.format} is not a known format; allowed: {', '.join(formats)}",
    )
    _require(math.isfinite(store.fps) and store.fps > 0, f"{p}.fps = {store.fps}: must be > 0 (frames per second)")
    if store.format == DataStoreConfig.LEROBOT:
        _require(
            abs(store.fps - round(store.fps)) < 1e-9,
            f"{p}.fps = {store.fps}: LeRobot datasets need a whole number of frames per second",
        )
        _require(
            store.repo_id.count("/") == 1 and all(store.repo_id.split("/")),
            f"{p}.repo_id {store.repo_id!r}: expected 'owner/name' (LeRobot's repo id)",
        )
    for name in ("episode_time_s", "reset_time_s", "max_input_age_ms", "max_frame_gap_s", "reset_timeout_s"):
        value = getattr(store, name)
        _require(math.isfinite(value) and value >= 0, f"{p}.{name} = {value}: must be a finite number >= 0")
    _require(store.teleop in TELEOPS, f"{p}.teleop {store.teleop!r} is not supported; allowed: {', '.join(repr(t) for t in TELEOPS)}")
    _require(
        store.video_codec in VIDEO_CODECS,
        f"{p}.video_codec {store.video_codec!r} is not supported; allowed: {', '.join(repr(c) for c in VIDEO_CODECS)}",
    )
    _require(store.control_topic.startswith("/"), f"{p}.control_topic {store.control_topic!r} must be an absolute topic name")
    _require(
        store.frame_gap_policy in FRAME_GAP_POLICIES,
        f"{p}.frame_gap_policy {store.frame_gap_policy!r} is not supported; allowed: {', '.join(repr(v) for v in FRAME_GAP_POLICIES)}",
    )
    _require(
        store.on_interrupt in ON_INTERRUPT,
        f"{p}.on_interrupt {store.on_interrupt!r} is not supported; allowed: {', '.join(repr(v) for v in ON_INTERRUPT)}",
    )
    for name in ("episode_info_topic", "reset_service"):
        value = getattr(store, name)
        _require(not value or value.startswith("/"), f"{p}.{name} {value!r} must be an absolute ROS name (or '' for off)")
    _require(
        not store.discard_failed or bool(store.episode_info_topic),
        f"{p}.discard_failed needs {p}.episode_info_topic: success comes from the robot's episode info",
    )
    if store.storage.type == DataStoreConfig.Storage.CLOUD:
        _require(
            bool(CLOUD_URL.match(store.storage.url)),
            f"{p}.storage.url {store.storage.url!r}: CLOUD storage needs a URL like s3://bucket/prefix",
        )
    elif store.storage.url:
        raise ConfigError(f"{p}.storage.url is set but storage.type is LOCAL; set type: CLOUD to upload there")
    robot = config.robot
    _require(len(robot.joints) > 0, "robot.joints is empty: observation.state and action are one value per joint")
    _require(bool(robot.command_topic), "robot.command_topic is required: the recorder records it as the action")
    for i, cam in enumerate(robot.cameras):
        _require(cam.width > 0 and cam.height > 0, f"robot.cameras[{i}] ({cam.name}): width and height are required to record it")
    _validate_environment_state(store)


def _validate_environment_state(store: joshua_pb2.DataStoreConfig) -> None:
    seen: set[str] = set()
    for i, source in enumerate(store.environment_state):
        p = f"ai.data_store.environment_state[{i}]"
        _require(source.topic.startswith("/"), f"{p}.topic {source.topic!r} must be an absolute topic name")
        _require(
            source.msg_type in ENVIRONMENT_STATE_TYPES,
            f"{p}.msg_type {source.msg_type!r} ({source.topic}) is not supported; allowed: "
            + ", ".join(ENVIRONMENT_STATE_TYPES),
        )
        size = ENVIRONMENT_STATE_TYPES[source.msg_type]
        _require(len(source.names) > 0, f"{p}.names is empty ({source.topic}): one name per value it holds")
        _require(
            size is None or len(source.names) == size,
            f"{p}.names has {len(source.names)} names but a {source.msg_type} holds {size} values",
        )
        for name in source.names:
            _require(bool(name) and name not in seen,
                     f"{p}.names: {name!r} is {'empty' if not name else 'already a name of the environment state'}")
            seen.add(name)
