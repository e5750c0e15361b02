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
from joshua.data.writers.files import FileEpisodeWriter


class ParquetEpisodeWriter(FileEpisodeWriter):
    format_name = "parquet"
    extension = "parquet"

    def _open_table(self, path: Path) -> Any:
        return arrow_table.open_writer(datasets.arrow_writer.ParquetWriter, path, self.schema)

    def _write_row(self, table: Any, row: dict[str, Any]) -> None:
        arrow_table.write_row(table, row)

    def _close_table(self, table: Any) -> None:
        arrow_table.close_writer(table)

    @classmethod
    def _read_rows(cls, path: Path, schema: DatasetSchema) -> list[dict[str, Any]]:
        return arrow_table.table_rows(pq.read_table(path))
