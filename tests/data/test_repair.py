"""`python -m joshua.data verify|repair <root>` on datasets copied off a crashed machine: the damage a
recorder that let LeRobot write in place could leave (a 0-byte stats.json, an info.json counting an
episode whose metadata never landed, a footer-less Parquet file) is found by `verify` and undone by
`repair`, after which stock LeRobot loads the dataset with its complete episodes."""

from __future__ import annotations

import contextlib
import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from joshua.data.__main__ import main
from joshua.data.writers import make_writer

from .helpers import frame, schema, store_config

REPO = Path(__file__).resolve().parents[2]
LENGTHS = [4, 6]


def cli(*args: str, process: bool = False) -> subprocess.CompletedProcess:
    """`python -m joshua.data ARGS`: its `main` called in this process (LeRobot imported once for the
    file instead of ~7 s per command), or with `process=True` the real `python -m` entry point."""
    command = [sys.executable, "-m", "joshua.data", *args]
    if process:
        return subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=180)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(args))
    return subprocess.CompletedProcess(command, code, out.getvalue(), err.getvalue())


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    spec = schema(height=48, width=64)
    root = tmp_path_factory.mktemp("clean") / "ds"
    writer = make_writer(root, spec, store_config("LEROBOT", repo_id="test/repair", video_codec="h264"))
    writer.open()
    for index, length in enumerate(LENGTHS):
        writer.begin_episode()
        for i in range(length):
            writer.add_frame(frame(index, i, spec, smooth=True))
        writer.end_episode()
    writer.close()
    return root


def copy_of(recorded: Path, tmp_path: Path) -> Path:
    import shutil

    return Path(shutil.copytree(recorded, tmp_path / "ds"))


def stock_loads(root: Path, episodes: int) -> None:
    from lerobot.datasets import LeRobotDataset

    ds = LeRobotDataset("test/repair", root=root, video_backend="pyav")
    assert ds.num_episodes == episodes and len(ds) == sum(LENGTHS[:episodes])
    spec = schema(height=48, width=64)
    np.testing.assert_allclose(ds[len(ds) - 1]["observation.state"].numpy(), frame(episodes - 1, LENGTHS[episodes - 1] - 1, spec, True).state)


@pytest.mark.slow
def test_a_clean_dataset_verifies(recorded):
    result = cli("verify", str(recorded))
    assert result.returncode == 0, result.stdout + result.stderr
    assert "lerobot dataset, 2 complete episode(s); verify: clean" in result.stdout


@pytest.mark.slow
def test_zero_byte_stats_json_is_rebuilt_from_the_episode_statistics(recorded, tmp_path):
    root = copy_of(recorded, tmp_path)
    good = json.loads((root / "meta/stats.json").read_text())
    (root / "meta/stats.json").write_bytes(b"")  # a kill while LeRobot rewrote it in place
    result = cli("verify", str(root))
    assert result.returncode == 1 and "meta/stats.json is not valid JSON" in result.stdout
    result = cli("repair", str(root))
    assert result.returncode == 0, result.stdout + result.stderr
    assert "meta/stats.json rebuilt" in result.stdout
    rebuilt = json.loads((root / "meta/stats.json").read_text())
    for key in ("observation.state", "action"):
        for stat in ("mean", "min", "max"):
            np.testing.assert_allclose(rebuilt[key][stat], good[key][stat], rtol=1e-5, atol=1e-6)
    stock_loads(root, 2)


@pytest.mark.slow
def test_info_counting_an_episode_without_metadata_is_lowered(recorded, tmp_path):
    from lerobot.datasets import LeRobotDataset

    root = copy_of(recorded, tmp_path)
    episode_files = sorted((root / "meta/episodes").glob("*/*.parquet"))
    episode_files[-1].unlink()  # info.json says 2, episode 1's metadata never landed
    with pytest.raises(Exception):  # noqa: B017 - whatever stock LeRobot raises: it does not load
        ds = LeRobotDataset("test/repair", root=root, video_backend="pyav")
        _ = ds[len(ds) - 1]
    result = cli("verify", str(root))
    assert result.returncode == 1 and "counts 2 episodes but episode 1 has no metadata row" in result.stdout
    result = cli("repair", str(root))
    assert result.returncode == 0, result.stdout + result.stderr
    assert "2 episodes / 10 frames -> 1 / 4" in result.stdout
    assert "data/chunk-000/file-001.parquet" in result.stdout  # its data went too
    stock_loads(root, 1)


@pytest.mark.slow
def test_a_footer_less_parquet_file_is_removed(recorded, tmp_path):
    root = copy_of(recorded, tmp_path)
    partial = root / "data/chunk-000/file-002.parquet"
    partial.write_bytes((root / "data/chunk-000/file-001.parquet").read_bytes()[:300])  # killed mid-write
    result = cli("verify", str(root))
    assert result.returncode == 1 and "file-002.parquet does not open" in result.stdout
    assert cli("repair", str(root)).returncode == 0
    assert not partial.exists() and cli("verify", str(root)).returncode == 0
    stock_loads(root, 2)


def test_file_formats_and_bad_roots(tmp_path):
    spec = schema()
    root = tmp_path / "pq"
    writer = make_writer(root, spec, store_config("PARQUET"))
    writer.open()
    writer.begin_episode()
    for i in range(3):
        writer.add_frame(frame(0, i, spec))
    writer.end_episode()
    writer.begin_episode()
    writer.add_frame(frame(1, 0, spec))  # open episode: .staging/ holds it (the "kill" comes now)
    (root / "data/episode_000001.parquet").write_bytes(b"PAR1")  # and an unmarked table
    result = cli("verify", str(root))
    assert result.returncode == 1 and ".staging/" in result.stdout and "episode_000001.parquet: no completion marker" in result.stdout
    assert cli("repair", str(root)).returncode == 0
    result = cli("verify", str(root))
    assert result.returncode == 0 and "parquet dataset, 1 complete episode(s)" in result.stdout
    result = cli("verify", str(tmp_path / "nothing"), process=True)
    assert result.returncode == 2 and "is not a dataset" in result.stderr
