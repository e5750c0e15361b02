"""The DATA_COLLECTION runner: open the dataset, start the ROS 2 recorder node (and, if asked, the
simulated robot and a teleoperator), run until stopped, print the summary.

This module is the application layer: it may start ROS; `joshua.data` and `joshua.ros` never
import it.
"""

from __future__ import annotations

import json
from pathlib import Path

from joshua.config import ConfigError
from joshua.config.data_store import validate_data_store
from joshua.data.episodes import StorageError
from joshua.data.recorder import SessionStats, build_session, dataset_root, unuploaded_message
from joshua.proto import joshua_pb2
from joshua.ros.recorder_node import run_node


def run_recording(config: joshua_pb2.SystemConfig) -> SessionStats:
    """DATA_COLLECTION entry: open the dataset, start the recorder node (+ sim, + teleop), run until stopped."""
    validate_data_store(config)
    if config.ai.data_store.teleop == "gamepad":   # no pad: say so before a dataset folder exists
        from joshua.ros.teleop import open_gamepad

        open_gamepad().close()
    try:
        session = build_session(config)
        session.open(start=False)  # the node starts episode one once every input has arrived
    except StorageError as err:
        raise ConfigError(str(err)) from err
    stats = run_node(config, session)
    print_summary(config, stats)
    if session.fatal is not None:
        raise SystemExit(f"recording stopped: {session.fatal}")
    if stats.unuploaded:
        raise SystemExit(unuploaded_message(config, session))
    return stats


def print_summary(config: joshua_pb2.SystemConfig, stats: SessionStats) -> None:
    """The session summary table on stderr, and its JSON twin (summary.json) in the run dir."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"recording summary: {dataset_root(config)}")
    table.add_column("metric")
    table.add_column("value", justify="right")
    for key, value in stats.summary().items():
        table.add_row(key, str(value))
    for reason, count in stats.drop_reasons.items():
        table.add_row(f"dropped: {reason}", str(count))
    Console(stderr=True).print(table)
    if config.run.output_dir:
        path = Path(config.run.output_dir) / "summary.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(stats.summary(), indent=2) + "\n")
