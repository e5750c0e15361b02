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
from joshua.config.enums import model_type_name
from joshua.config.secrets import redact_config
from joshua.proto import joshua_pb2
from joshua.tracking.base import NullTracker
from joshua.tracking.mlflow_tracker import PARENT_RUN_ENV, PARENT_RUN_FILE, RUN_ID_FILE, MlflowTracker

log = logging.getLogger(__name__)
BACKENDS = ("mlflow", "none")


def find_parent_run(run_dir: Path) -> str | None:
    """The sweep's parent run id: env var first, else the file the sweep callback wrote."""
    import os

    if os.environ.get(PARENT_RUN_ENV):
        return os.environ[PARENT_RUN_ENV]
    marker = run_dir.parent / PARENT_RUN_FILE
    return marker.read_text().strip() if marker.is_file() else None


def resumed_run(resume: str) -> str | None:
    """The MLflow run id of the run a `resume=<dir>` continues: the id file in that run dir (the
    path may name the run dir, its checkpoints/ or one checkpoint in it)."""
    if not resume:
        return None
    path = Path(resume).resolve()
    for folder in (path, *list(path.parents)[:2]):
        marker = folder / RUN_ID_FILE
        if marker.is_file():
            return marker.read_text().strip() or None
    return None


def _overrides(folder: Path) -> list[str]:
    """Hydra's command-line overrides of a run (its .hydra/overrides.yaml), [] outside Hydra."""
    import yaml

    try:
        data = yaml.safe_load((folder / "overrides.yaml").read_text())
    except (OSError, yaml.YAMLError):
        return []
    return [str(o) for o in data] if isinstance(data, list) else []


def describe_run(config: joshua_pb2.SystemConfig, run_dir: Path, in_sweep: bool) -> str:
    """A run name that says what ran: task (or policy for backend=lerobot), backend, the experiment
    / search preset, and for a sweep's job its number and the values swept for it (the job's
    overrides less the sweep's own)."""
    training = config.ai.training
    backend = training.backend or "mjx"
    what = training.task.name or (training.lerobot.policy.type if training.HasField("lerobot") else "")
    parts = [p for p in (what, backend) if p]
    job = _overrides(run_dir / ".hydra")
    parts += [o for o in job if o.split("=", 1)[0] in ("experiment", "hparams_search")]
    if training.resume:
        parts.append("resumed")
    if in_sweep:
        fixed = _fixed_keys(_sweep_overrides(run_dir.parent))
        swept = [o for o in job if _key(o) not in fixed and _key(o) not in ("experiment", "hparams_search")]
        parts.append(f"#{run_dir.name}")
        parts += swept
    return " ".join(parts) or config.run.name or run_dir.name


def _key(override: str) -> str:
    return override.split("=", 1)[0].lstrip("+~")


def _fixed_keys(sweep_overrides: list[str]) -> set[str]:
    """The keys a sweep gave one value for every job (not `a=1,2`, `choice(...)`, `range(...)`):
    the rest of a job's overrides (those and the keys a sweeper such as Optuna chose) are its own."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        parsed = OverridesParser.create().parse_overrides(sweep_overrides)
    except Exception:  # an override Hydra itself accepted but this parser does not: name nothing fixed
        return set()
    return {o.key_or_group for o in parsed if not o.is_sweep_override()}


def _sweep_overrides(sweep_dir: Path) -> list[str]:
    import yaml

    try:
        data = yaml.safe_load((sweep_dir / "multirun.yaml").read_text())
        return [str(o) for o in data["hydra"]["overrides"]["task"]]
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return []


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
    backend = config.ai.tracking.backend or "none"
    if backend == "none":
        return NullTracker()
    if backend != "mlflow":
        raise ConfigError(f"ai.tracking.backend {backend!r} is not supported; allowed: {', '.join(BACKENDS)}")
    run_dir = Path(config.run.output_dir or ".")
    parent = find_parent_run(run_dir) if config.run.output_dir else None
    run_name = config.ai.tracking.run_name or describe_run(config, run_dir, in_sweep=bool(parent))
    tags = run_tags(config)
    continued = resumed_run(config.ai.training.resume)
    if continued:  # the run this one continues: a tag, and its parent unless a sweep's parent is
        tags["resumed_from_run"] = continued
        parent = parent or continued
    tracker = MlflowTracker(
        config.ai.tracking,
        run_name=run_name,
        parent_run_id=parent,
        tags=tags,
    )
    if config.run.output_dir:
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / RUN_ID_FILE).write_text(tracker.run_id + "\n")
    # Every field, defaults included, so runs compare side by side (seed 0 vs 1) in the UI.
    tracker.log_params(  # secrets redacted: credentials come from the environment, never from the tracker
        json_format.MessageToDict(redact_config(config), always_print_fields_with_no_presence=True,
                                  preserving_proto_field_name=True)
    )
    for artifact, dest in ((run_dir / SYSTEM_CONFIG_FILENAME, None), (run_dir / ".hydra", "hydra")):
        if artifact.exists():
            tracker.log_artifact(artifact, dest)
    return tracker
