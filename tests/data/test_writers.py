"""Every format round-trips frames (images exactly, or within codec tolerance for LeRobot video),
indices continue on reopen, discard leaves nothing, crash leftovers are removed."""

from __future__ import annotations

import json

import numpy as np
import pytest

from joshua.data.episodes import StorageError
from joshua.data.writers import make_writer, read_episodes
from joshua.proto import joshua_pb2

from .helpers import frame, schema, store_config

FILE_FORMATS = ["HUGGINGFACE", "PARQUET", "CSV", "JSONL"]


def record(writer, episode_lengths, spec, smooth=False, start=0):
    written = {}
    for n, length in enumerate(episode_lengths):
        index = writer.begin_episode()
        assert index == start + n
        frames = [frame(index, i, spec, smooth) for i in range(length)]
        for f in frames:
            writer.add_frame(f)
        info = writer.end_episode()
        assert info.index == index and info.length == length
        written[index] = frames
    return written


def assert_round_trip(episodes, written, spec, image_atol=0, mean_atol=0.0):
    assert [e.index for e in episodes] == sorted(written)
    for ep in episodes:
        frames = written[ep.index]
        assert len(ep) == len(frames)
        np.testing.assert_array_equal(ep.state, np.stack([f.state for f in frames]))
        np.testing.assert_array_equal(ep.action, np.stack([f.action for f in frames]))
        np.testing.assert_allclose(ep.timestamp, np.arange(len(frames)) / spec.fps, atol=1e-6)
        assert ep.task == [f.task for f in frames]
        for cam in spec.cameras:
            want = np.stack([f.images[cam.name] for f in frames]).astype(np.int16)
            got = ep.images[cam.name].astype(np.int16)
            assert got.shape == want.shape
            if image_atol == 0:
                np.testing.assert_array_equal(got, want)
            else:
                assert np.abs(got - want).mean() <= mean_atol, f"{cam.name}: mean error too large"


@pytest.mark.parametrize("fmt", FILE_FORMATS)
def test_file_formats_round_trip_exactly_and_resume(tmp_path, fmt):
    spec = schema()
    root = tmp_path / fmt.lower()
    writer = make_writer(root, spec, store_config(fmt))
    assert writer.open() == 0
    written = record(writer, [5, 3], spec)
    writer.close()

    reopened = make_writer(root, spec, store_config(fmt))
    assert reopened.open() == 2  # numbering continues
    written.update(record(reopened, [4], spec, start=2))
    reopened.close()
    assert_round_trip(read_episodes(root, store_config(fmt).format), written, spec)
    info = json.loads((root / "info.json").read_text())
    assert info["format"] == fmt.lower() and info["metadata"]["task"] == "reach"


def test_hf_dataset_loads_with_datasets(tmp_path):
    from joshua.data.writers.hf_datasets import load_hf_dataset

    spec = schema()
    writer = make_writer(tmp_path / "hf", spec, store_config("HUGGINGFACE"))
    writer.open()
    written = record(writer, [4, 2], spec)
    writer.close()
    ds = load_hf_dataset(tmp_path / "hf")
    assert len(ds) == 6 and ds.features["observation.images.front"].__class__.__name__ == "Image"
    np.testing.assert_array_equal(np.asarray(ds[5]["observation.images.wrist"]), written[1][1].images["wrist"])
    assert ds[5]["episode_index"] == 1 and ds[5]["frame_index"] == 1


@pytest.mark.parametrize("fmt", ["PARQUET", "JSONL"])
def test_discard_and_crash_leftovers(tmp_path, fmt):
    spec = schema()
    root = tmp_path / "ds"
    writer = make_writer(root, spec, store_config(fmt))
    writer.open()
    written = record(writer, [3], spec)
    writer.begin_episode()
    for i in range(4):
        writer.add_frame(frame(1, i, spec))
    writer.discard_episode()  # the re-recorded episode gets the same index
    assert writer.begin_episode() == 1
    writer.add_frame(frame(1, 0, spec))
    # simulate a crash: the staged episode stays, plus an orphan data file with no marker. A dead
    # process writes nothing more: let this one's in-flight image writes land first, or one lands
    # inside the staging folder while the reopened writer removes it.
    writer._pool.shutdown(wait=True)
    (root / "data" / f"episode_000009.{writer.extension}").write_bytes(b"half")
    reopened = make_writer(root, spec, store_config(fmt))
    assert reopened.open() == 1
    assert not (root / ".staging").exists()
    assert not (root / "data" / f"episode_000009.{writer.extension}").exists()
    reopened.close()
    assert_round_trip(read_episodes(root, store_config(fmt).format), written, spec)


def test_schema_mismatch_on_reopen_is_an_error(tmp_path):
    writer = make_writer(tmp_path / "ds", schema(), store_config("CSV"))
    writer.open()
    writer.close()
    with pytest.raises(StorageError, match="schema"):
        make_writer(tmp_path / "ds", schema(height=12), store_config("CSV")).open()
    with pytest.raises(StorageError, match="'csv' dataset"):
        make_writer(tmp_path / "ds", schema(), store_config("JSONL")).open()


def test_lerobot_round_trip_within_codec_tolerance(tmp_path):
    from lerobot.datasets import LeRobotDataset

    spec = schema(height=48, width=64)
    root = tmp_path / "lr"
    config = store_config("LEROBOT", repo_id="test/arm", video_codec="h264")
    writer = make_writer(root, spec, config)
    assert writer.open() == 0
    written = record(writer, [6, 4], spec, smooth=True)
    writer.close()
    reopened = make_writer(root, spec, config)
    assert reopened.open() == 2
    written.update(record(reopened, [5], spec, smooth=True, start=2))
    reopened.close()

    ds = LeRobotDataset("test/arm", root=root)  # LeRobot's own loader, default arguments
    assert ds.num_episodes == 3 and len(ds) == 15
    assert ds.meta.info.codebase_version == "v3.0"
    assert_round_trip(read_episodes(root, joshua_pb2.DataStoreConfig.LEROBOT), written, spec, image_atol=1, mean_atol=3.0)


def test_lerobot_image_mode_is_lossless(tmp_path):
    spec = schema()
    writer = make_writer(tmp_path / "lr", spec, store_config("LEROBOT", use_images=True))
    writer.open()
    written = record(writer, [3, 2], spec)
    writer.close()
    assert_round_trip(read_episodes(tmp_path / "lr", joshua_pb2.DataStoreConfig.LEROBOT), written, spec)
