"""Tracking hook: the one interface training reports through (metrics, params, artifacts, tags).

Trainers call a `Tracker`; they never import a tracking library. `NullTracker` drops everything.
`make_tracker(config)` returns the tracker `ai.tracking.backend` selects, as a context manager
whose exit ends the run: the MLflow backend (joshua.tracking.runs.open_tracker) where it is
present, else a NullTracker.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

log = logging.getLogger(__name__)


@runtime_checkable
class Tracker(Protocol):
    def log_metrics(self, metrics: Mapping[str, float], step: int) -> None: ...
    def log_params(self, params: Mapping[str, Any]) -> None: ...
    def log_artifact(self, path: str | os.PathLike, artifact_path: str | None = None) -> None: ...
    def set_tags(self, tags: Mapping[str, Any]) -> None: ...


class NullTracker:
    """Accepts every call and records nothing."""

    def log_metrics(self, metrics: Mapping[str, float], step: int) -> None:
        pass

    def log_params(self, params: Mapping[str, Any]) -> None:
        pass

    def log_artifact(self, path: str | os.PathLike, artifact_path: str | None = None) -> None:
        pass

    def set_tags(self, tags: Mapping[str, Any]) -> None:
        pass

    def finish(self, status: str = "FINISHED", error: str | None = None) -> None:
        pass

    def __enter__(self) -> NullTracker:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> bool:
        return False


def make_tracker(config: Any) -> Any:
    """Tracker for this run (use with `with`): NullTracker for backend "" / "none"."""
    backend = config.ai.tracking.backend if config.ai.HasField("tracking") else ""
    if backend in ("", "none"):
        return NullTracker()
    try:
        from joshua.tracking.runs import open_tracker
    except ImportError as err:
        log.warning("tracking backend %r unavailable (%s); not tracking", backend, err)
        return NullTracker()
    return open_tracker(config)


__all__ = ["NullTracker", "Tracker", "make_tracker"]
