"""Tracking hook: the one interface training reports through (metrics, params, artifacts, tags).

Trainers call a `Tracker`; they never import a tracking library. `NullTracker` drops everything.
`make_tracker(config)` returns the tracker `ai.tracking.backend` selects, as a context manager
whose exit ends the run: the MLflow backend (joshua.tracking.runs.open_tracker) where it is
present, else a NullTracker.
"""

from __future__ import annotations

import logging
from typing import Any

from joshua.tracking.base import NullTracker, Tracker

log = logging.getLogger(__name__)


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
