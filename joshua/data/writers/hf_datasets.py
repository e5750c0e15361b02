"""HUGGINGFACE format: one Arrow file per episode, written by `datasets.arrow_writer.ArrowWriter`.

Load one episode with `datasets.Dataset.from_file("data/episode_000000.arrow")`, the whole set with
`load_hf_dataset(root)` (memory-mapped, lazily decoded: Arrow is what `datasets` itself caches in).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import datasets
import pyarrow as pa

from joshua.data.episodes import DatasetSchema
from joshua.data.writers import arrow_table


class HFDatasetsWriter(arrow_table.ArrowTableEpisodeWriter):
    format_name = "huggingface"
    extension = "arrow"

    arrow_writer_cls = datasets.arrow_writer.ArrowWriter

    @classmethod
    def _read_rows(cls, path: Path, schema: DatasetSchema) -> list[dict[str, Any]]:
        with pa.memory_map(str(path)) as source:
            return arrow_table.table_rows(pa.ipc.open_stream(source).read_all())


def load_hf_dataset(root: str | Path) -> datasets.Dataset:
    """All completed episodes of a HUGGINGFACE-format dataset as one `datasets.Dataset`."""
    root = Path(root)
    parts = [
        datasets.Dataset.from_file(str(root / f"data/episode_{i:06d}.arrow"))
        for i in HFDatasetsWriter.completed_indices(root)
    ]
    return datasets.concatenate_datasets(parts)
