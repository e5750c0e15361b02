"""CSV format: one CSV file per episode, one column per joint, images as PNG files by path.

Columns: episode_index, frame_index, timestamp, stamp, task, observation.state.<joint>…,
action.<joint>…, observation.environment_state.<name>… (only in a dataset that records
environment state), observation.images.<camera> (path relative to the dataset root). Floats are
written with Python's shortest round-trip repr, so values read back bit-exactly.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any

import numpy as np

from joshua.data.episodes import ENV_STATE_KEY, DatasetSchema
from joshua.data.writers.files import FileEpisodeWriter


def _columns(schema: DatasetSchema) -> list[str]:
    return [
        "episode_index",
        "frame_index",
        "timestamp",
        "stamp",
        "task",
        *(f"observation.state.{n}" for n in schema.state_names),
        *(f"action.{n}" for n in schema.action_names),
        *(f"{ENV_STATE_KEY}.{n}" for n in schema.env_state_names),
        *(cam.key for cam in schema.cameras),
    ]


class CSVEpisodeWriter(FileEpisodeWriter):
    format_name = "csv"
    extension = "csv"
    images_as_files = True

    def _open_table(self, path: Path) -> Any:
        f = open(path, "w", newline="", encoding="utf-8")  # noqa: SIM115 - closed in _close_table
        writer = csv.DictWriter(f, fieldnames=_columns(self.schema))
        writer.writeheader()
        return f, writer

    def _write_row(self, table: Any, row: dict[str, Any]) -> None:
        _f, writer = table
        flat = {k: v for k, v in row.items() if k not in ("observation.state", "action", ENV_STATE_KEY)}
        flat.update({f"observation.state.{n}": float(v) for n, v in zip(self.schema.state_names, row["observation.state"], strict=True)})
        flat.update({f"action.{n}": float(v) for n, v in zip(self.schema.action_names, row["action"], strict=True)})
        if self.schema.env_state_names:
            flat.update({f"{ENV_STATE_KEY}.{n}": float(v) for n, v in zip(self.schema.env_state_names, row[ENV_STATE_KEY], strict=True)})
        writer.writerow(flat)

    def _close_table(self, table: Any) -> None:
        f, _writer = table
        f.flush()
        f.close()

    @classmethod
    def _read_rows(cls, path: Path, schema: DatasetSchema) -> list[dict[str, Any]]:
        rows = []
        with open(path, newline="", encoding="utf-8") as f:
            for raw in csv.DictReader(io.StringIO(f.read())):
                row = {
                    **raw,
                    "timestamp": float(raw["timestamp"]),
                    "observation.state": np.array([float(raw[f"observation.state.{n}"]) for n in schema.state_names], np.float32),
                    "action": np.array([float(raw[f"action.{n}"]) for n in schema.action_names], np.float32),
                }
                if schema.env_state_names:
                    row[ENV_STATE_KEY] = np.array([float(raw[f"{ENV_STATE_KEY}.{n}"]) for n in schema.env_state_names], np.float32)
                rows.append(row)
        return rows
