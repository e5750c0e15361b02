"""Rows → Arrow-backed tables through `datasets`' own writers (shared by hf_datasets and parquet).

`datasets.arrow_writer.ArrowWriter` / `ParquetWriter` stream rows to one file in batches and
store the `datasets.Features` in the file's schema metadata, so `datasets` reads the episode back
with typed columns (images as `datasets.Image`, decoded to PIL on access).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import datasets
import numpy as np
import pyarrow as pa

from joshua.data.episodes import ENV_STATE_KEY, DatasetSchema
from joshua.data.writers.files import FileEpisodeWriter

WRITER_BATCH_SIZE = 30  # rows per record batch / row group: ~1 s of frames


def features(schema: DatasetSchema) -> datasets.Features:
    columns: dict[str, Any] = {
        "episode_index": datasets.Value("int64"),
        "frame_index": datasets.Value("int64"),
        "timestamp": datasets.Value("float64"),
        "stamp": datasets.Value("float64"),
        "task": datasets.Value("string"),
        "observation.state": datasets.Sequence(datasets.Value("float32"), length=len(schema.state_names)),
        "action": datasets.Sequence(datasets.Value("float32"), length=len(schema.action_names)),
    }
    if schema.env_state_names:
        columns[ENV_STATE_KEY] = datasets.Sequence(datasets.Value("float32"), length=len(schema.env_state_names))
    for cam in schema.cameras:
        columns[cam.key] = datasets.Image()
    return datasets.Features(columns)


def open_writer(writer_cls: type, path: Path, schema: DatasetSchema) -> Any:
    return writer_cls(features=features(schema), path=str(path), writer_batch_size=WRITER_BATCH_SIZE)


def write_row(writer: Any, row: dict[str, Any]) -> None:
    writer.write({k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in row.items()})


def close_writer(writer: Any) -> None:
    writer.finalize()
    writer.close()


def table_rows(table: pa.Table) -> list[dict[str, Any]]:
    rows = table.to_pylist()
    for row in rows:
        row["observation.state"] = np.asarray(row["observation.state"], dtype=np.float32)
        row["action"] = np.asarray(row["action"], dtype=np.float32)
        if ENV_STATE_KEY in row:
            row[ENV_STATE_KEY] = np.asarray(row[ENV_STATE_KEY], dtype=np.float32)
    return rows


class ArrowTableEpisodeWriter(FileEpisodeWriter):
    """An episode as one table file written by a `datasets` writer class (`arrow_writer_cls`)."""

    arrow_writer_cls: type

    def _open_table(self, path: Path) -> Any:
        return open_writer(self.arrow_writer_cls, path, self.schema)

    def _write_row(self, table: Any, row: dict[str, Any]) -> None:
        write_row(table, row)

    def _close_table(self, table: Any) -> None:
        close_writer(table)
