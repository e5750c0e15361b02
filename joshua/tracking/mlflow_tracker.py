"""MLflow experiment tracking: one MLflow run per training job, nested under a sweep's parent run.

Uses `MlflowClient` with explicit run ids rather than mlflow's fluent "active run" globals, so
sequential Hydra multirun jobs in one process can never collide ("Run ... is already active"), and
a job always ends its own run: FINISHED, FAILED (with the error as a tag) or KILLED (Ctrl-C).
Metrics are buffered and sent with `log_batch`, so tracking stays a small fraction of training time.
"""

from __future__ import annotations

import getpass
import importlib.metadata
import logging
import os
import platform
import socket
import subprocess
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from joshua.proto import joshua_pb2

log = logging.getLogger(__name__)

DEFAULT_TRACKING_URI = "sqlite:///outputs/mlflow.db"
PARENT_RUN_FILE = "mlflow_parent_run_id"  # written into a sweep's dir by the Hydra callback
PARENT_RUN_ENV = "JOSHUA_MLFLOW_PARENT_RUN_ID"
RUN_ID_FILE = "mlflow_run_id"  # written into a run's dir, so a resumed run finds the run it continues
# MLflow 3's UI opens an experiment on its GenAI tracing page unless the experiment says it is for
# model training (the UI's ExperimentKind enum; mlflow/server/js reads this tag).
EXPERIMENT_KIND_TAG = "mlflow.experimentKind"
EXPERIMENT_KIND = "custom_model_development"
# MLflow's limits (mlflow.utils.validation): key length, param value length, batch sizes.
MAX_KEY = 250
MAX_PARAM_VALUE = 6000
PARAMS_PER_BATCH = 100
METRICS_PER_BATCH = 1000
TRUNCATED = "...[truncated]"


def flatten(data: Any, prefix: str = "") -> dict[str, Any]:
    """Nested dicts/lists → {"a.b.0.c": value}; empty containers are kept as their repr."""
    if isinstance(data, Mapping) and data:
        out: dict[str, Any] = {}
        for key, value in data.items():
            out.update(flatten(value, f"{prefix}.{key}" if prefix else str(key)))
        return out
    if isinstance(data, list | tuple) and data:
        out = {}
        for i, value in enumerate(data):
            out.update(flatten(value, f"{prefix}.{i}" if prefix else str(i)))
        return out
    return {prefix: data}


def fit_param(key: str, value: Any) -> tuple[str, str]:
    """Clip a param to MLflow's limits: long values end in a marker, long keys keep their tail."""
    text = str(value)
    if len(text) > MAX_PARAM_VALUE:
        text = text[: MAX_PARAM_VALUE - len(TRUNCATED)] + TRUNCATED
    if len(key) > MAX_KEY:
        key = "..." + key[-(MAX_KEY - 3) :]
    return key, text


def resolve_uri(uri: str) -> str:
    """Default store, and sqlite paths made absolute (Hydra jobs may change directory)."""
    uri = uri or DEFAULT_TRACKING_URI
    if uri.startswith("sqlite:///") and not uri.startswith("sqlite:////"):
        path = Path(uri.removeprefix("sqlite:///")).resolve()
        path.parent.mkdir(parents=True, exist_ok=True)
        uri = f"sqlite:///{path}"
    return uri


def _git_state() -> dict[str, str]:
    root = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=5, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain"], cwd=root, capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return {"git.commit": "unknown"}
    return {"git.commit": commit, "git.dirty": str(bool(dirty)).lower(), "mlflow.source.git.commit": commit}


def _version(package: str) -> str:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def environment_tags() -> dict[str, str]:
    """Where and with what a run ran: host, git state, library versions."""
    return {
        "host": socket.gethostname(),
        "mlflow.user": getpass.getuser(),
        "python": platform.python_version(),
        "jax.version": _version("jax"),
        "torch.version": _version("torch"),
        "mujoco.version": _version("mujoco"),
        **_git_state(),
    }


class MlflowTracker:
    """A run in an MLflow store. Use as a context manager: the exit status becomes the run status."""

    def __init__(
        self,
        tracking: joshua_pb2.TrackingConfig,
        run_name: str = "",
        parent_run_id: str | None = None,
        tags: Mapping[str, str] | None = None,
        flush_interval_s: float = 5.0,
    ):
        from mlflow import MlflowClient

        self.uri = resolve_uri(tracking.uri)
        self.client = MlflowClient(tracking_uri=self.uri)
        self.experiment_id = self._experiment(tracking.experiment or "default")
        all_tags = {**environment_tags(), **dict(tracking.tags), **dict(tags or {})}
        if parent_run_id:
            all_tags["mlflow.parentRunId"] = parent_run_id
        run = self.client.create_run(self.experiment_id, tags=all_tags, run_name=run_name or tracking.run_name or None)
        self.run_id = run.info.run_id
        self.flush_interval_s = flush_interval_s
        self._metrics: list = []
        self._last_flush = time.monotonic()
        self.seconds_in_tracking = 0.0  # time spent inside this tracker's calls (its cost to the run)
        self.started = time.perf_counter()
        self.finished = False
        log.info("mlflow run %s in %s (experiment %s)", self.run_id, self.uri, self.experiment_id)

    def _experiment(self, name: str) -> str:
        found = self.client.get_experiment_by_name(name)
        if found is not None:
            if EXPERIMENT_KIND_TAG not in found.tags:  # one made before we marked ours (or by hand)
                self.client.set_experiment_tag(found.experiment_id, EXPERIMENT_KIND_TAG, EXPERIMENT_KIND)
            return found.experiment_id
        location = None
        if self.uri.startswith("sqlite:"):  # keep artifacts beside the db, not in ./mlruns
            location = (Path(self.uri.removeprefix("sqlite:///")).parent / "mlartifacts" / name).as_uri()
        try:
            return self.client.create_experiment(name, artifact_location=location,
                                                 tags={EXPERIMENT_KIND_TAG: EXPERIMENT_KIND})
        except Exception:  # another job created it first (parallel launchers)
            found = self.client.get_experiment_by_name(name)
            if found is None:
                raise
            return found.experiment_id

    # -- the Tracker interface ------------------------------------------------------------------
    def log_params(self, params: Mapping[str, Any]) -> None:
        from mlflow.entities import Param

        start = time.perf_counter()
        fitted = dict(fit_param(k, v) for k, v in flatten(dict(params)).items())
        items = [Param(k, v) for k, v in fitted.items()]
        for i in range(0, len(items), PARAMS_PER_BATCH):
            self.client.log_batch(self.run_id, params=items[i : i + PARAMS_PER_BATCH])
        self.seconds_in_tracking += time.perf_counter() - start

    def log_metrics(self, metrics: Mapping[str, float], step: int) -> None:
        from mlflow.entities import Metric

        start = time.perf_counter()
        now_ms = int(time.time() * 1000)
        self._metrics.extend(
            Metric(k, float(v), now_ms, int(step)) for k, v in metrics.items() if v is not None
        )
        if len(self._metrics) >= METRICS_PER_BATCH or time.monotonic() - self._last_flush >= self.flush_interval_s:
            self.flush()
        self.seconds_in_tracking += time.perf_counter() - start

    def flush(self) -> None:
        while self._metrics:
            batch, self._metrics = self._metrics[:METRICS_PER_BATCH], self._metrics[METRICS_PER_BATCH:]
            self.client.log_batch(self.run_id, metrics=batch)
        self._last_flush = time.monotonic()

    def set_tags(self, tags: Mapping[str, Any]) -> None:
        from mlflow.entities import RunTag

        items = [RunTag(str(k)[:MAX_KEY], str(v)[:MAX_PARAM_VALUE]) for k, v in tags.items()]
        for i in range(0, len(items), PARAMS_PER_BATCH):
            self.client.log_batch(self.run_id, tags=items[i : i + PARAMS_PER_BATCH])

    def log_artifact(self, path: str | os.PathLike, artifact_path: str | None = None) -> None:
        start = time.perf_counter()
        path = Path(path)
        if path.is_dir():
            self.client.log_artifacts(self.run_id, str(path), artifact_path)
        elif path.is_file():
            self.client.log_artifact(self.run_id, str(path), artifact_path)
        else:
            log.warning("artifact %s does not exist; not logged", path)
        self.seconds_in_tracking += time.perf_counter() - start

    def finish(self, status: str = "FINISHED", error: str | None = None) -> None:
        if self.finished:
            return
        self.finished = True
        try:
            self.flush()
            wall = max(time.perf_counter() - self.started, 1e-9)
            self.log_metrics({"tracking/seconds": self.seconds_in_tracking,
                              "tracking/overhead_fraction": self.seconds_in_tracking / wall}, step=0)
            self.flush()
            if error:
                self.set_tags({"error": error})
        finally:
            self.client.set_terminated(self.run_id, status=status)

    def __enter__(self) -> MlflowTracker:
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            self.finish("FINISHED")
        elif issubclass(exc_type, KeyboardInterrupt):
            self.finish("KILLED", error="KeyboardInterrupt")
        else:
            self.finish("FAILED", error=f"{exc_type.__name__}: {exc}")
        return False
