"""Dataset writers, one per DataStoreConfig.Format, all behind `joshua.data.episodes.EpisodeWriter`."""

from __future__ import annotations

from pathlib import Path

from joshua.data.episodes import DatasetSchema, Episode, EpisodeWriter
from joshua.proto import joshua_pb2

Format = joshua_pb2.DataStoreConfig.Format


def writer_class(fmt: int) -> type[EpisodeWriter]:
    """The writer class for a DataStoreConfig.Format value (imports only what that format needs)."""
    if fmt == Format.LEROBOT:
        from joshua.data.writers.lerobot import LeRobotWriter

        return LeRobotWriter
    if fmt == Format.HUGGINGFACE:
        from joshua.data.writers.hf_datasets import HFDatasetsWriter

        return HFDatasetsWriter
    if fmt == Format.PARQUET:
        from joshua.data.writers.parquet import ParquetEpisodeWriter

        return ParquetEpisodeWriter
    if fmt == Format.CSV:
        from joshua.data.writers.csv import CSVEpisodeWriter

        return CSVEpisodeWriter
    if fmt == Format.JSONL:
        from joshua.data.writers.jsonl import JSONLEpisodeWriter

        return JSONLEpisodeWriter
    allowed = ", ".join(n for n in Format.DESCRIPTOR.values_by_name if n != "FORMAT_UNSPECIFIED")
    raise ValueError(f"data_store.format {Format.Name(fmt) if fmt in Format.values() else fmt} has no writer; allowed: {allowed}")


def make_writer(root: str | Path, schema: DatasetSchema, config: joshua_pb2.DataStoreConfig) -> EpisodeWriter:
    return writer_class(config.format)(root, schema, config)


def read_episodes(root: str | Path, fmt: int) -> list[Episode]:
    """Every completed episode of the dataset at `root`, decoded (tests, inspection, conversion)."""
    return writer_class(fmt).read_episodes(root)


def read_episode_meta(root: str | Path, fmt: int) -> list[dict]:
    """Per completed episode: index, length, max_frame_gap_s, frame_gap_exceeded, info (the robot's
    last episode info), success (info's, or None) and metadata (the DataStore metadata block)."""
    return writer_class(fmt).read_episode_meta(root)
