"""Open the tracker a config asks for, with the run's identity already logged.

`open_tracker(config)` returns a context manager: a NullTracker for `tracking.backend: none` (no
store is touched), or an MlflowTracker that has logged the flattened config as params, the compiled
`system_config.pbtxt` and Hydra's `.hydra/` as artifacts, and the task/backend/model/device tags.
Inside a Hydra sweep it nests under the sweep's parent run.
"""

from __future__ import annotations

import logging
from pathlib import Path

from google.protobuf import json_format

from joshua.config import SYSTEM_CONFIG_FILENAME, ConfigError
from joshua.config.secrets import redact_config
from joshua.models.registry import model_type_name
from joshua.proto import joshua_pb2
from joshua.tracking.mlflow_tracker import PARENT_RUN_ENV, PARENT_RUN_FILE, MlflowTracker

log = logging.getLogger(__name__)
BACKENDS = ("mlflow", "none")


def find_parent_run(run_dir: Path) -> str | None:
    """The sweep's parent run id: env var first, else the file the sweep callback wrote."""
    import os

    if os.environ.get(PARENT_RUN_ENV):
        return os.environ[PARENT_RUN_ENV]
    marker = run_dir.parent / PARENT_RUN_FILE
    return marker.read_text().strip() if marker.is_file() else None


def run_tags(config: joshua_pb2.SystemConfig) -> dict[str, str]:
    training = config.ai.training
    tags = {
        "task": training.task.name,
        "backend": training.backend,
        "operation_mode": joshua_pb2.OperationMode.Name(config.operation_mode),
    }
    if config.ai.HasField("model"):
        tags["model"] = model_type_name(config.ai.model.type)
    return {k: v for k, v in tags.items() if v}


def open_tracker(config: joshua_pb2.SystemConfig):
    """Tracker for this run (use with `with`); its exit marks the run FINISHED / FAILED / KILLED."""
    from joshua.tracking import NullTracker

    backend = config.ai.tracking.backend or "none"
    if backend == "none":
        return NullTracker()
    if backend != "mlflow":
        raise ConfigError(f"ai.tracking.backend {backend!r} is not supported; allowed: {', '.join(BACKENDS)}")
    run_dir = Path(config.run.output_dir or ".")
    parent = find_parent_run(run_dir) if config.run.output_dir else None
    run_name = config.ai.tracking.run_name or config.run.name or run_dir.name
    if parent:  # a sweep job: its dir is the Hydra job number, which tells siblings apart in the UI
        run_name = f"{run_name} #{run_dir.name}"
    tracker = MlflowTracker(
        config.ai.tracking,
        run_name=run_name,
        parent_run_id=parent,
        tags=run_tags(config),
    )
    # Every field, defaults included, so runs compare side by side (seed 0 vs 1) in the UI.
    tracker.log_params(  # secrets redacted: credentials come from the environment, never from the tracker
        json_format.MessageToDict(redact_config(config), always_print_fields_with_no_presence=True,
                                  preserving_proto_field_name=True)
    )
    for artifact, dest in ((run_dir / SYSTEM_CONFIG_FILENAME, None), (run_dir / ".hydra", "hydra")):
        if artifact.exists():
            tracker.log_artifact(artifact, dest)
    return tracker
