"""PARQUET format: one Parquet file per episode (row group = 30 frames), via `datasets`' ParquetWriter.

Readable by anything that reads Parquet (pyarrow, pandas, DuckDB, `datasets.load_dataset("parquet")`);
image columns are structs `{bytes: PNG, path: null}`, the `datasets.Image` storage layout.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import datasets
import pyarrow.parquet as pq

from joshua.data.episodes import DatasetSchema
from joshua.data.writers import arrow_table


class ParquetEpisodeWriter(arrow_table.ArrowTableEpisodeWriter):
    format_name = "parquet"
    extension = "parquet"

    arrow_writer_cls = datasets.arrow_writer.ParquetWriter

    @classmethod
    def _read_rows(cls, path: Path, schema: DatasetSchema) -> list[dict[str, Any]]:
        return arrow_table.table_rows(pq.read_table(path))
