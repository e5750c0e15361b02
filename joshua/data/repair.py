"""Check and repair a dataset on disk, whatever wrote it and however it was stopped.

`verify(root)` lists what is wrong (nothing for a dataset that is exactly its completed episodes);
`repair(root)` makes it so: it finishes or undoes an interrupted save (our journal), removes scratch
and files that no committed episode refers to, lowers a LeRobot `info.json` that counts episodes
whose metadata or data never landed, and rebuilds `stats.json` from the per-episode statistics
when it is unreadable or covers an episode that was removed. Meant for datasets copied off a
crashed machine (`python -m joshua.data verify|repair <root>`); the recorder itself recovers on
open. Works for LeRobot v3.0 datasets (ours or any other) and for our per-episode formats.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from joshua.data.episodes import StorageError
from joshua.data.storage import atomic_write_json

log = logging.getLogger(__name__)


@dataclass
class Report:
    root: Path
    format: str
    episodes: int = 0
    problems: list[str] = field(default_factory=list)
    actions: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems


def detect_format(root: Path) -> str:
    root = Path(root)
    if (root / "meta" / "info.json").is_file():
        return "lerobot"
    if (root / "info.json").is_file():
        try:
            return json.loads((root / "info.json").read_text())["format"]
        except (json.JSONDecodeError, KeyError) as err:
            raise StorageError(f"{root}/info.json is not readable ({err})") from err
    raise StorageError(f"{root} is not a dataset: no meta/info.json (LeRobot) and no info.json (parquet/csv/jsonl/huggingface)")


def verify(root: str | Path, load: bool = True) -> Report:
    """What is wrong with the dataset at `root` (Report.problems empty: nothing); changes nothing."""
    root = Path(root)
    fmt = detect_format(root)
    if fmt == "lerobot":
        return _verify_lerobot(root, load)
    return _verify_files(root, fmt)


def repair(root: str | Path) -> Report:
    """Make the dataset at `root` exactly its completed episodes; returns what was done (and what is
    still wrong, if anything could not be repaired)."""
    root = Path(root)
    fmt = detect_format(root)
    actions = _repair_lerobot(root) if fmt == "lerobot" else _repair_files(root, fmt)
    report = verify(root)
    report.actions = actions
    return report


# ---------------------------------------------------------------------------------------------
# LeRobot v3.0
# ---------------------------------------------------------------------------------------------


@dataclass
class _LeRobotState:
    info: dict
    rows: dict[int, dict[str, Any]]  # episode index -> its metadata row (no stats)
    row_files: dict[int, str]  # episode index -> the meta/episodes file holding it
    data_rows: dict[str, set[int]]  # data file -> episode indices it holds
    unreadable: list[tuple[str, str]]  # parquet files that do not open (a kill mid-write), with the error
    videos: set[str]


def _read_json(path: Path) -> tuple[Any, str]:
    try:
        return json.loads(path.read_text()), ""
    except FileNotFoundError:
        return None, "missing"
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        return None, f"not valid JSON ({err}; {path.stat().st_size} bytes)"


def _scan_lerobot(root: Path, info: dict) -> _LeRobotState:
    import pyarrow.parquet as pq

    rows: dict[int, dict[str, Any]] = {}
    row_files: dict[int, str] = {}
    data_rows: dict[str, set[int]] = {}
    unreadable: list[tuple[str, str]] = []
    for path in sorted((root / "meta" / "episodes").glob("*/*.parquet")):
        rel = path.relative_to(root).as_posix()
        try:
            names = [n for n in pq.read_schema(path).names if not n.startswith("stats/")]
            table = pq.read_table(path, columns=names)
        except Exception as err:  # pyarrow raises ArrowInvalid, OSError, ... for a truncated file
            unreadable.append((rel, type(err).__name__))
            continue
        for row in table.to_pylist():
            rows[int(row["episode_index"])] = row
            row_files[int(row["episode_index"])] = rel
    for path in sorted((root / "data").glob("*/*.parquet")):
        rel = path.relative_to(root).as_posix()
        try:
            column = pq.read_table(path, columns=["episode_index"]).column("episode_index").to_pylist()
        except Exception as err:
            unreadable.append((rel, type(err).__name__))
            continue
        data_rows[rel] = {int(e) for e in column}
    videos = {p.relative_to(root).as_posix() for p in (root / "videos").glob("*/*/*.mp4")} if (root / "videos").is_dir() else set()
    return _LeRobotState(info, rows, row_files, data_rows, unreadable, videos)


def _episode_files(info: dict, row: dict) -> tuple[str, list[str]]:
    """The data file and the video files an episode's metadata row refers to."""
    data = info["data_path"].format(chunk_index=row["data/chunk_index"], file_index=row["data/file_index"])
    videos = []
    if info.get("video_path"):
        for key, spec in info["features"].items():
            if spec["dtype"] == "video":
                videos.append(
                    info["video_path"].format(
                        video_key=key, chunk_index=row[f"videos/{key}/chunk_index"], file_index=row[f"videos/{key}/file_index"]
                    )
                )
    return data, videos


def _complete_prefix(state: _LeRobotState) -> int:
    """How many episodes, counted from 0, have a metadata row, their data rows and their videos."""
    n = 0
    while n < state.info["total_episodes"] and n in state.rows:
        data, videos = _episode_files(state.info, state.rows[n])
        if n not in state.data_rows.get(data, set()) or not all(v in state.videos for v in videos):
            break
        n += 1
    return n


def _verify_lerobot(root: Path, load: bool) -> Report:
    from joshua.data.writers.lerobot import CREATE, JOURNAL, STAGE

    report = Report(root, "lerobot")
    info, why = _read_json(root / "meta" / "info.json")
    if info is None:
        report.problems.append(f"meta/info.json is {why}")
        return report
    stats_path = root / "meta" / "stats.json"
    if stats_path.exists():
        _, why = _read_json(stats_path)
        if why:
            report.problems.append(f"meta/stats.json is {why}")
    for rel, what in ((JOURNAL, "an interrupted save (repair finishes or undoes it)"), (STAGE, "an unsaved episode's scratch"), (CREATE, "scratch")):
        if (root / rel).exists():
            report.problems.append(f"{rel}/: {what}")
    for path in root.iterdir():
        if path.is_dir() and (path.name.startswith("tmp") or path.name == "images"):
            report.problems.append(f"{path.name}/: scratch of an unsaved episode")
    state = _scan_lerobot(root, info)
    report.problems += [f"{rel} does not open ({why}): written only in part" for rel, why in state.unreadable]
    total = info["total_episodes"]
    n = _complete_prefix(state)
    report.episodes = n
    if n < total:
        missing = "metadata row" if n not in state.rows else "data rows or videos"
        report.problems.append(f"meta/info.json counts {total} episodes but episode {n} has no {missing}")
    referenced_data, referenced_videos, referenced_rows = set(), set(), set()
    frames = 0
    for index in range(n):
        data, videos = _episode_files(info, state.rows[index])
        referenced_data.add(data)
        referenced_videos.update(videos)
        referenced_rows.add(state.row_files[index])
        frames += int(state.rows[index]["length"])
    if n == total and frames != info["total_frames"]:
        report.problems.append(f"meta/info.json counts {info['total_frames']} frames; the episodes hold {frames}")
    for index in sorted(set(state.rows) - set(range(n))):
        report.problems.append(f"{state.row_files[index]}: metadata of episode {index}, which is not committed")
    for rel in sorted(set(state.data_rows) - referenced_data):
        report.problems.append(f"{rel}: data no committed episode refers to")
    for rel in sorted(state.videos - referenced_videos):
        report.problems.append(f"{rel}: video no committed episode refers to")
    if load and report.ok and n > 0:
        try:
            from lerobot.datasets import LeRobotDataset

            from joshua.data.writers.lerobot import video_backend

            ds = LeRobotDataset(f"local/{root.name}", root=root, video_backend=video_backend())
            if ds.num_episodes != n or len(ds) != frames:
                report.problems.append(f"LeRobot loads {ds.num_episodes} episodes / {len(ds)} frames, expected {n} / {frames}")
            else:
                _ = ds[len(ds) - 1]
        except Exception as err:  # whatever stock LeRobot raises is the finding
            report.problems.append(f"stock LeRobotDataset fails to load it: {type(err).__name__}: {err}")
    return report


def _repair_lerobot(root: Path) -> list[str]:
    from joshua.data.writers.lerobot import LeRobotWriter

    actions = LeRobotWriter.recover(root)
    info_path = root / "meta" / "info.json"
    info, why = _read_json(info_path)
    if info is None:
        raise StorageError(f"{info_path} is {why}: nothing says what the dataset holds, so it cannot be repaired")
    state = _scan_lerobot(root, info)
    for rel, _why in state.unreadable:
        (root / rel).unlink()
        actions.append(f"removed {rel} (written only in part)")
    if state.unreadable:
        state = _scan_lerobot(root, info)
    total = info["total_episodes"]
    n = _complete_prefix(state)
    keep_data, keep_videos, keep_rows = set(), set(), set()
    frames = 0
    for index in range(n):
        data, videos = _episode_files(info, state.rows[index])
        keep_data.add(data)
        keep_videos.update(videos)
        keep_rows.add(state.row_files[index])
        frames += int(state.rows[index]["length"])
    removed_episode = False
    for index in sorted(set(state.rows) - set(range(n))):
        rel = state.row_files[index]
        if rel in keep_rows:
            actions.append(f"left {rel}: it also holds committed episodes (episode {index} stays listed there)")
            continue
        if (root / rel).exists():
            (root / rel).unlink()
            actions.append(f"removed {rel} (metadata of uncommitted episode {index})")
            removed_episode = True
    for rel in sorted(set(state.data_rows) - keep_data):
        (root / rel).unlink()
        actions.append(f"removed {rel} (data no committed episode refers to)")
    for rel in sorted(state.videos - keep_videos):
        (root / rel).unlink()
        actions.append(f"removed {rel} (video no committed episode refers to)")
    if n != total or frames != info["total_frames"]:
        actions.append(f"meta/info.json: {total} episodes / {info['total_frames']} frames -> {n} / {frames}")
        info["total_episodes"], info["total_frames"] = n, frames
        info["splits"] = {"train": f"0:{n}"}
        atomic_write_json(info_path, info)
        removed_episode = True
    _, why = _read_json(root / "meta" / "stats.json")
    if n > 0 and (why or removed_episode):
        _rebuild_stats(root, info, n)
        actions.append(f"meta/stats.json rebuilt from the statistics of episodes 0..{n - 1}" + (f" (it was {why})" if why else ""))
    return actions


def _rebuild_stats(root: Path, info: dict, n: int) -> None:
    import pyarrow.parquet as pq
    from lerobot.datasets.compute_stats import aggregate_stats

    per_episode: dict[int, dict[str, dict[str, np.ndarray]]] = {}
    for path in sorted((root / "meta" / "episodes").glob("*/*.parquet")):
        for row in pq.read_table(path).to_pylist():
            index = int(row["episode_index"])
            if index >= n:
                continue
            stats: dict[str, dict[str, np.ndarray]] = {}
            for key, value in row.items():
                if key.startswith("stats/") and value is not None:
                    feature, stat = key[len("stats/") :].rsplit("/", 1)
                    if feature in info["features"]:
                        stats.setdefault(feature, {})[stat] = np.asarray(value, dtype=np.float64)
            per_episode[index] = stats
    aggregated = aggregate_stats([per_episode[i] for i in range(n)])
    atomic_write_json(root / "meta" / "stats.json", _jsonable(aggregated))


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


# ---------------------------------------------------------------------------------------------
# Our per-episode formats (parquet, csv, jsonl, huggingface)
# ---------------------------------------------------------------------------------------------


def _file_writer(root: Path, fmt: str):
    from joshua.data.episodes import DatasetSchema
    from joshua.data.writers import writer_class
    from joshua.proto import joshua_pb2

    info = json.loads((root / "info.json").read_text())
    enum = joshua_pb2.DataStoreConfig.Format
    name = {"huggingface": "HUGGINGFACE"}.get(fmt, fmt.upper())
    if name not in enum.keys():  # noqa: SIM118 - proto enum
        raise StorageError(f"{root}/info.json: unknown format {fmt!r}")
    cls = writer_class(enum.Value(name))
    return cls(root, DatasetSchema.from_dict(info["schema"]), joshua_pb2.DataStoreConfig())


def _verify_files(root: Path, fmt: str) -> Report:
    from joshua.data.writers.files import MARKER_DIR, STAGING_DIR

    writer = _file_writer(root, fmt)
    report = Report(root, fmt)
    done = writer.completed_indices(root)
    report.episodes = len(done)
    if (root / STAGING_DIR).exists():
        report.problems.append(f"{STAGING_DIR}/: an unsaved episode's scratch")
    data = root / "data"
    for path in sorted(data.glob(f"episode_*.{writer.extension}")) if data.is_dir() else []:
        if int(path.stem.split("_")[1]) not in done:
            report.problems.append(f"data/{path.name}: no completion marker in {MARKER_DIR}/ (an unsaved episode)")
    for index in done:
        marker, why = _read_json(root / writer.marker_rel(index))
        if marker is None:
            report.problems.append(f"{writer.marker_rel(index)} is {why}")
            continue
        for rel in marker.get("files", []):
            if not (root / rel).exists():
                report.problems.append(f"{rel} (episode {index}) is missing")
    if done != list(range(len(done))):
        report.problems.append(f"episode numbers are not 0..{len(done) - 1}: {done}")
    return report


def _repair_files(root: Path, fmt: str) -> list[str]:
    from joshua.data.writers.files import STAGING_DIR

    writer = _file_writer(root, fmt)
    before = verify(root).problems
    writer._recover()  # the writer's own open-time recovery: staging and unmarked files go
    return [f"fixed: {p}" for p in before if p.startswith((STAGING_DIR, "data/"))]
