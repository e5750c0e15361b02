"""Nothing lost: SIGKILL of a recording process at a random frame, or in the middle of a LeRobot save,
loses at most the open episode; the dataset still loads and a restart continues the numbering.
Unwritable paths are refused at start."""

from __future__ import annotations

import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from joshua.data.episodes import StorageError
from joshua.data.storage import check_writable
from joshua.data.writers import make_writer, read_episodes
from joshua.proto import joshua_pb2

from .helpers import frame, schema, store_config

REPO = Path(__file__).resolve().parents[2]


def start_worker(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "tests.data.record_worker", *args],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )


def kill_after_saves(proc: subprocess.Popen, saves: int, extra_s: float) -> dict[int, int]:
    """Read the worker's lines until `saves` episodes are saved, wait `extra_s`, SIGKILL it; returns
    the saved episodes' lengths by index, as the worker reported them."""
    saved: dict[int, int] = {}
    assert proc.stdout is not None
    while len(saved) < saves:
        line = proc.stdout.readline()
        assert line, "worker ended before saving enough episodes"
        if line.startswith("saved"):
            saved[int(line.split()[1])] = int(line.split()[2])
    time.sleep(extra_s)
    proc.send_signal(signal.SIGKILL)
    rest, _ = proc.communicate(timeout=30)
    saved.update({int(line.split()[1]): int(line.split()[2]) for line in rest.splitlines() if line.startswith("saved")})
    return saved


@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["LEROBOT", "PARQUET"])
def test_sigkill_at_a_random_frame_loses_only_the_open_episode(tmp_path, fmt):
    from lerobot.datasets import LeRobotDataset

    root = tmp_path / "ds"
    rng = random.Random(fmt)
    fps, frames = 30.0, 12  # 0.4 s episodes, saved back to back
    proc = start_worker("session", fmt, str(root), "--frames", str(frames), "--fps", str(fps))
    saved = kill_after_saves(proc, saves=2, extra_s=rng.uniform(0.0, frames / fps))
    spec = schema(height=48, width=64, fps=fps)
    config = store_config(fmt, repo_id="test/crash", video_codec="h264")
    writer = make_writer(root, spec, config)
    next_index = writer.open()
    # every episode reported saved survived; at most one more (committed just before the kill, not yet
    # reported); nothing partial: the counts on disk agree with what loads
    assert len(saved) <= next_index <= len(saved) + 1 and next_index == writer.num_episodes
    writer.begin_episode()  # the restart resumes at the next index
    for i in range(5):
        writer.add_frame(frame(next_index, i, spec, smooth=True))
    assert writer.end_episode().index == next_index
    writer.close()
    episodes = read_episodes(root, config.format)
    assert [e.index for e in episodes] == list(range(next_index + 1))
    # an episode ends on wall time (episode_time_s), so a stalled machine makes it a frame or two
    # shorter or longer: each must hold what the worker reported saving, and the resumed one its 5
    assert all(len(e) == saved[e.index] for e in episodes if e.index in saved) and len(episodes[-1]) == 5
    assert all(abs(len(e) - frames) <= frames for e in episodes[:-1])
    if fmt == "LEROBOT":
        ds = LeRobotDataset("test/crash", root=root)
        assert ds.num_episodes == next_index + 1
        _ = ds[len(ds) - 1]["observation.images.front"]  # video of the resumed episode decodes


def _stock_load(root, expect_episodes: int, lengths: list[int], spec):
    """Open `root` with stock LeRobot only (no recovery of ours first) and check its last frame."""
    from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata

    meta = LeRobotDatasetMetadata("test/crash", root=root)
    assert meta.total_episodes == expect_episodes
    ds = LeRobotDataset("test/crash", root=root, video_backend="pyav")
    assert ds.num_episodes == expect_episodes and len(ds) == sum(lengths[:expect_episodes])
    last = ds[len(ds) - 1]
    np.testing.assert_allclose(
        last["observation.state"].numpy(), frame(expect_episodes - 1, lengths[expect_episodes - 1] - 1, spec, True).state
    )
    assert last["observation.images.front"].shape == (3, spec.cameras[0].height, spec.cameras[0].width)
    return ds


@pytest.mark.slow
def test_a_kill_at_any_step_of_a_lerobot_save_leaves_a_dataset_stock_lerobot_loads(tmp_path, monkeypatch):
    """The dataset is copied at every step of publishing a save (what a SIGKILL there leaves, and what
    a copy taken right then holds): stock LeRobot loads each copy with exactly the committed episodes,
    and `repair` makes each one clean."""
    from joshua.data.repair import repair, verify
    from joshua.data.writers import lerobot as lerobot_writer

    spec = schema(height=48, width=64)
    root = tmp_path / "ds"
    config = store_config("LEROBOT", repo_id="test/crash", video_codec="h264")
    writer = make_writer(root, spec, config)
    writer.open()
    lengths = [5, 7]  # episode 1 has a new task: tasks.parquet is replaced too
    writer.begin_episode()
    for i in range(lengths[0]):
        writer.add_frame(frame(0, i, spec, smooth=True))
    writer.end_episode()
    snapshots: list[tuple[str, Path]] = []

    def snapshot(dataset_root: Path, step: str) -> None:
        copy = tmp_path / f"at_{len(snapshots):02d}"
        shutil.copytree(dataset_root, copy)
        snapshots.append((step, copy))

    monkeypatch.setattr(lerobot_writer, "PUBLISH_HOOK", snapshot)
    writer.begin_episode()
    for i in range(lengths[1]):
        writer.add_frame(frame(1, i, spec, smooth=True))
    writer.end_episode()
    writer.close()
    steps = [step for step, _ in snapshots]
    assert steps[0] == "journal" and steps[-1] == "cleanup"
    for wanted in ("meta/info.json", "meta/stats.json", "meta/tasks.parquet"):
        assert wanted in steps
    assert sum(step.startswith("videos/") for step in steps) == 2 and any(step.startswith("data/") for step in steps)
    commit = steps.index("meta/info.json")
    for n, (step, copy) in enumerate(snapshots):
        committed = 2 if n > commit else 1  # the hook runs before its step: info.json's rename is the commit
        _stock_load(copy, committed, lengths, spec)
        report = repair(copy)
        assert report.ok and report.episodes == committed, (step, report)
        assert verify(copy).ok
        _stock_load(copy, committed, lengths, spec)
    _stock_load(root, 2, lengths, spec)


@pytest.mark.slow
def test_sigkill_at_many_moments_of_back_to_back_saves_stock_lerobot_loads_every_time(tmp_path):
    """Real SIGKILLs at random moments while 0.13 s episodes are saved back to back (most of the time
    is spent saving): after every kill stock LeRobot opens the dataset as it is, with every reported
    episode, before our recorder ever touches it again."""
    from lerobot.datasets import LeRobotDataset

    from joshua.data.repair import verify

    root = tmp_path / "ds"
    rng = random.Random(30)
    fps, frames = 30.0, 4
    reported: list[int] = []
    for _attempt in range(5):
        proc = start_worker("session", "LEROBOT", str(root), "--frames", str(frames), "--fps", str(fps))
        reported += list(kill_after_saves(proc, saves=1, extra_s=rng.uniform(0.0, 0.6)))
        ds = LeRobotDataset("test/crash", root=root, video_backend="pyav")
        assert max(reported) + 1 <= ds.num_episodes <= max(reported) + 2  # + the one committed just before the kill
        assert len(ds) == sum(int(n) for n in ds.meta.episodes["length"])
        _ = ds[len(ds) - 1]["observation.images.front"]
        problems = verify(root, load=False).problems
        assert all("interrupted save" in p or "scratch" in p or "not committed" in p or "refers to" in p for p in problems), problems


def test_unwritable_base_path_fails_at_start_with_the_path(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(StorageError, match="is a file, not a folder"):
        check_writable(blocker / "dataset")
    with pytest.raises(StorageError, match="MiB free"):
        check_writable(tmp_path / "ds", min_free_bytes=2**62)


def test_write_failure_at_the_episode_boundary_keeps_earlier_episodes(tmp_path):
    """A real OS write failure at save time (a file where the marker folder must be: ENOTDIR)."""
    spec = schema()
    root = tmp_path / "ds"
    writer = make_writer(root, spec, store_config("JSONL"))
    writer.open()
    writer.begin_episode()
    for i in range(3):
        writer.add_frame(frame(0, i, spec))
    writer.end_episode()
    writer.begin_episode()
    for i in range(3):
        writer.add_frame(frame(1, i, spec))
    (root / "meta").rename(tmp_path / "meta_moved")  # the marker folder's parent goes away ...
    (root / "meta").write_text("")  # ... and a file blocks it: writing the marker fails (ENOTDIR)
    with pytest.raises(StorageError, match="episode 1 could not be saved.*earlier episodes"):
        writer.end_episode()
    (root / "meta").unlink()
    (tmp_path / "meta_moved").rename(root / "meta")
    writer.close()
    reopened = make_writer(root, spec, store_config("JSONL"))
    assert reopened.open() == 1
    reopened.close()
    assert [e.index for e in read_episodes(root, joshua_pb2.DataStoreConfig.JSONL)] == [0]


@pytest.mark.slow
def test_lerobot_save_failure_rolls_back_and_earlier_episodes_load(tmp_path):
    from lerobot.datasets import LeRobotDataset

    spec = schema(height=48, width=64)
    root = tmp_path / "ds"
    config = store_config("LEROBOT", repo_id="test/fail", video_codec="h264")
    writer = make_writer(root, spec, config)
    writer.open()
    for index in range(2):
        writer.begin_episode()
        for i in range(4):
            writer.add_frame(frame(index, i, spec, smooth=True))
        if index == 0:
            writer.end_episode()
    blocker = root / "data" / "chunk-000" / "file-001.parquet"
    blocker.mkdir()  # where LeRobot will write episode 1's table: the write fails (EISDIR)
    with pytest.raises(StorageError, match="episode 1 could not be saved.*earlier episodes are intact"):
        writer.end_episode()
    blocker.rmdir()
    ds = LeRobotDataset("test/fail", root=root)
    assert ds.num_episodes == 1 and len(ds) == 4
    reopened = make_writer(root, spec, config)
    assert reopened.open() == 1
    reopened.close()
