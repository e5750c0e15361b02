"""`observation.environment_state` (world state beside the joint state): every format records and
reads it back exactly, stock LeRobot loads it as a feature with names and stats, frames that do not
fit the schema are refused, and a dataset without it is written as it always was."""

from __future__ import annotations

import csv
import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from joshua.data.episodes import ENV_STATE_KEY, DatasetSchema, Frame, StorageError
from joshua.data.writers import make_writer, read_episodes
from joshua.data.writers.arrow_table import features
from joshua.data.writers.lerobot import lerobot_features
from joshua.proto import joshua_pb2

from .helpers import JOINTS, frame, schema, store_config
from .test_writers import assert_round_trip, record

ALL_FORMATS = ["LEROBOT", "HUGGINGFACE", "PARQUET", "CSV", "JSONL"]
ENV_NAMES = ("cube_x", "cube_y", "cube_z", "lid_angle")


def env_schema() -> DatasetSchema:
    return schema(env_state_names=ENV_NAMES)


def write_env_dataset(root, fmt, spec, lengths=(4, 3), **fields):
    # LeRobot in image mode: lossless, so the images compare exactly beside the environment state
    config = store_config(fmt, use_images=True, **fields) if fmt == "LEROBOT" else store_config(fmt)
    writer = make_writer(root, spec, config)
    assert writer.open() == 0
    written = record(writer, list(lengths), spec)
    writer.close()
    return written, config


def assert_env_state(episodes, written):
    assert [e.index for e in episodes] == sorted(written)
    for ep in episodes:
        want = np.stack([f.env_state for f in written[ep.index]])
        assert ep.env_state is not None
        assert ep.env_state.dtype == np.float32 and ep.env_state.shape == (len(ep), len(ENV_NAMES))
        np.testing.assert_array_equal(ep.env_state, want)


@pytest.mark.parametrize("fmt", ALL_FORMATS)
def test_every_format_round_trips_environment_state(tmp_path, fmt):
    spec = env_schema()
    root = tmp_path / fmt.lower()
    written, config = write_env_dataset(root, fmt, spec)
    episodes = read_episodes(root, config.format)
    assert_env_state(episodes, written)
    assert_round_trip(episodes, written, spec)  # the other columns are untouched by it


@pytest.mark.parametrize("fmt", ["HUGGINGFACE", "PARQUET", "CSV", "JSONL"])
def test_file_formats_store_it_in_their_own_way(tmp_path, fmt):
    spec = env_schema()
    root = tmp_path / fmt.lower()
    written, _ = write_env_dataset(root, fmt, spec, lengths=(2,))
    info = json.loads((root / "info.json").read_text())
    assert info["schema"]["env_state_names"] == list(ENV_NAMES)
    assert DatasetSchema.from_dict(info["schema"]) == spec
    first = written[0][0].env_state
    data = root / f"data/episode_000000.{fmt.lower() if fmt != 'HUGGINGFACE' else 'arrow'}"
    if fmt == "CSV":
        with open(data, newline="") as f:
            row = next(csv.DictReader(f))
        assert [float(row[f"{ENV_STATE_KEY}.{n}"]) for n in ENV_NAMES] == first.tolist()
    elif fmt == "JSONL":
        row = json.loads(data.read_text().splitlines()[0])
        assert row[ENV_STATE_KEY] == first.tolist()
    else:
        feature = features(spec)[ENV_STATE_KEY]
        assert feature.length == len(ENV_NAMES) and feature.feature.dtype == "float32"


def test_stock_lerobot_loads_environment_state_with_names_and_stats(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.utils.feature_utils import dataset_to_policy_features

    spec = env_schema()
    root = tmp_path / "lr"
    written, _ = write_env_dataset(root, "LEROBOT", spec, repo_id="test/env")
    ds = LeRobotDataset("test/env", root=root)
    feature = ds.meta.features[ENV_STATE_KEY]
    assert feature["names"] == list(ENV_NAMES) and feature["dtype"] == "float32"
    assert tuple(feature["shape"]) == (len(ENV_NAMES),)
    np.testing.assert_array_equal(ds[0][ENV_STATE_KEY].numpy(), written[0][0].env_state)
    np.testing.assert_array_equal(ds[5][ENV_STATE_KEY].numpy(), written[1][1].env_state)  # episode 1, frame 1
    # ACT and diffusion take it as their environment-state input
    assert dataset_to_policy_features(ds.meta.features)[ENV_STATE_KEY].type.name == "ENV"

    every = np.concatenate([np.stack([f.env_state for f in frames]) for frames in written.values()]).astype(np.float64)
    stats = ds.meta.stats[ENV_STATE_KEY]
    np.testing.assert_allclose(np.asarray(stats["min"]), every.min(axis=0), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(stats["max"]), every.max(axis=0), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(stats["mean"]), every.mean(axis=0), rtol=1e-5, atol=1e-6)
    on_disk = json.loads((root / "meta/stats.json").read_text())
    assert len(on_disk[ENV_STATE_KEY]["mean"]) == len(ENV_NAMES)
    # per episode too: `python -m joshua.data repair` rebuilds stats.json from these
    (row,) = pq.read_table(root / "meta/episodes/chunk-000/file-001.parquet").to_pylist()
    np.testing.assert_allclose(row[f"stats/{ENV_STATE_KEY}/mean"], every[4:].mean(axis=0), rtol=1e-5, atol=1e-6)


def test_verify_and_repair_keep_environment_state(tmp_path):
    from joshua.data.repair import repair, verify

    root = tmp_path / "lr"
    written, config = write_env_dataset(root, "LEROBOT", env_schema())
    (root / "meta/stats.json").write_bytes(b"")  # repair rebuilds it from the per-episode stats
    assert not verify(root).ok
    assert repair(root).ok
    stats = json.loads((root / "meta/stats.json").read_text())
    every = np.concatenate([np.stack([f.env_state for f in frames]) for frames in written.values()])
    np.testing.assert_allclose(stats[ENV_STATE_KEY]["max"], every.max(axis=0), rtol=1e-6)
    assert_env_state(read_episodes(root, config.format), written)


def test_lerobot_reopen_with_other_environment_state_is_refused(tmp_path):
    root = tmp_path / "lr"
    _, config = write_env_dataset(root, "LEROBOT", env_schema(), lengths=(2,))
    with pytest.raises(StorageError, match=rf"feature '{ENV_STATE_KEY}'"):
        make_writer(root, schema(env_state_names=ENV_NAMES[:2]), config).open()
    with pytest.raises(StorageError, match=rf"has feature\(s\) \['{ENV_STATE_KEY}'\] that this robot does not give"):
        make_writer(root, schema(), config).open()


def test_file_format_reopen_with_other_environment_state_is_refused(tmp_path):
    root = tmp_path / "pq"
    _, config = write_env_dataset(root, "PARQUET", env_schema(), lengths=(2,))
    with pytest.raises(StorageError, match="schema"):
        make_writer(root, schema(), config).open()


def test_check_frame_refuses_what_does_not_fit():
    spec = env_schema()
    good = frame(0, 0, spec)
    spec.check_frame(good)
    missing = Frame(images=good.images, state=good.state, action=good.action)
    with pytest.raises(ValueError, match=rf"frame has no {ENV_STATE_KEY} \(expected 4 values"):
        spec.check_frame(missing)
    short = Frame(images=good.images, state=good.state, action=good.action, env_state=np.zeros(3))
    with pytest.raises(ValueError, match=rf"{ENV_STATE_KEY} has shape \(3,\), expected \(4,\)"):
        spec.check_frame(short)
    matrix = Frame(images=good.images, state=good.state, action=good.action, env_state=np.zeros((1, 4)))
    with pytest.raises(ValueError, match=r"has shape \(1, 4\), expected \(4,\)"):
        spec.check_frame(matrix)
    unexpected = Frame(images=good.images, state=good.state, action=good.action, env_state=np.zeros(4))
    with pytest.raises(ValueError, match=rf"frame has {ENV_STATE_KEY} of shape \(4,\), but the dataset records none"):
        schema().check_frame(unexpected)


@pytest.mark.parametrize("fmt", ["JSONL", "LEROBOT"])
def test_writer_refuses_a_frame_without_environment_state(tmp_path, fmt):
    spec = env_schema()
    config = store_config(fmt, use_images=True) if fmt == "LEROBOT" else store_config(fmt)
    writer = make_writer(tmp_path / "ds", spec, config)
    writer.open()
    writer.begin_episode()
    good = frame(0, 0, spec)
    with pytest.raises(ValueError, match=f"frame has no {ENV_STATE_KEY}"):
        writer.add_frame(Frame(images=good.images, state=good.state, action=good.action))
    writer.close()


def test_frame_env_state_becomes_float32():
    f = Frame(images={}, state=[0.0], action=[0.0], env_state=[1.5, 2.5])
    assert f.env_state.dtype == np.float32 and f.env_state.tolist() == [1.5, 2.5]
    assert Frame(images={}, state=[0.0], action=[0.0]).env_state is None


def test_schema_from_config_concatenates_sources_in_order():
    config = joshua_pb2.SystemConfig()
    for name in JOINTS:
        config.robot.joints.add(name=name)
    store = config.ai.data_store
    store.environment_state.add(topic="/cube", msg_type="geometry_msgs/PointStamped", names=["cube_x", "cube_y", "cube_z"])
    store.environment_state.add(topic="/lid", msg_type="std_msgs/Float64MultiArray", names=["lid_angle"])
    spec = DatasetSchema.from_config(config)
    assert spec.env_state_names == ENV_NAMES
    assert DatasetSchema.from_dict(spec.to_dict()) == spec
    assert DatasetSchema.from_config(joshua_pb2.SystemConfig()).env_state_names == ()


def test_without_environment_state_nothing_changes():
    spec = schema()
    assert "env_state_names" not in spec.to_dict()  # info.json stays byte-for-byte what it was
    assert DatasetSchema.from_dict(spec.to_dict()).env_state_names == ()  # datasets recorded before it still load
    assert ENV_STATE_KEY not in features(spec)
    assert ENV_STATE_KEY not in lerobot_features(spec)
    assert list(lerobot_features(spec)) == ["observation.images.front", "observation.images.wrist", "observation.state", "action", "capture_time"]


def test_file_dataset_without_environment_state_reads_none(tmp_path):
    spec = schema()
    written, config = write_env_dataset(tmp_path / "csv", "CSV", spec, lengths=(2,))
    with open(tmp_path / "csv/data/episode_000000.csv", newline="") as f:
        header = next(csv.reader(f))
    assert not any(c.startswith(ENV_STATE_KEY) for c in header)
    (episode,) = read_episodes(tmp_path / "csv", config.format)
    assert episode.env_state is None
