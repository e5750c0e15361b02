"""JSONL format: one JSON Lines file per episode, one object per frame, images as PNG files by path.

Each line: {"episode_index", "frame_index", "timestamp", "stamp", "task", "observation.state": [...],
"action": [...], "observation.images.<camera>": "images/<camera>/episode_…/frame_….png"}, plus
"observation.environment_state": [...] (after "action") in a dataset that records environment state.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from joshua.data.episodes import ENV_STATE_KEY, DatasetSchema
from joshua.data.writers.files import FileEpisodeWriter


class JSONLEpisodeWriter(FileEpisodeWriter):
    format_name = "jsonl"
    extension = "jsonl"
    images_as_files = True

    def _open_table(self, path: Path) -> Any:
        return open(path, "w", encoding="utf-8")  # noqa: SIM115 - closed in _close_table

    def _write_row(self, table: Any, row: dict[str, Any]) -> None:
        record = {k: ([float(x) for x in v] if isinstance(v, np.ndarray) else v) for k, v in row.items()}
        table.write(json.dumps(record) + "\n")

    def _close_table(self, table: Any) -> None:
        table.flush()
        table.close()

    @classmethod
    def _read_rows(cls, path: Path, schema: DatasetSchema) -> list[dict[str, Any]]:
        rows = []
        with open(path, encoding="utf-8") as f:
            for line in f:
                row = json.loads(line)
                row["observation.state"] = np.asarray(row["observation.state"], np.float32)
                row["action"] = np.asarray(row["action"], np.float32)
                if ENV_STATE_KEY in row:
                    row[ENV_STATE_KEY] = np.asarray(row[ENV_STATE_KEY], np.float32)
                rows.append(row)
        return rows
