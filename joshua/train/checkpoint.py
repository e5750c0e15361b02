"""Checkpoints: `state.msgpack` (params, optimiser state, normaliser, RNG key, step counters;
flax.serialization) + `metadata.json` (task, observation/action spec, normaliser stats, network,
step, full config), one folder per save under `<run>/checkpoints/`, and a `latest` pointer.

A folder is written under a temporary name and renamed into place, and `latest` is replaced
atomically, so a run killed mid-save still resumes from the previous complete checkpoint.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

import jax
import numpy as np
from flax import serialization

STATE_FILE = "state.msgpack"
METADATA_FILE = "metadata.json"
LATEST_FILE = "latest"
CHECKPOINTS_DIR = "checkpoints"


def save_checkpoint(run_dir: str | Path, state: Any, metadata: dict[str, Any]) -> Path:
    """Write `<run_dir>/checkpoints/step_<env steps>/` and point `latest` at it."""
    root = Path(run_dir) / CHECKPOINTS_DIR
    root.mkdir(parents=True, exist_ok=True)
    host = jax.device_get(state)
    step = int(host.env_steps)
    final = root / f"step_{step:012d}"
    tmp = root / f".tmp_{final.name}_{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    (tmp / STATE_FILE).write_bytes(serialization.to_bytes(host))
    meta = {**metadata, "env_steps": step, "update": int(host.update),
            "normalizer": {"mean": np.asarray(host.normalizer.mean).tolist(),
                           "var": np.asarray(host.normalizer.var).tolist(),
                           "count": float(host.normalizer.count)}}
    (tmp / METADATA_FILE).write_text(json.dumps(meta, indent=2, default=_json_default))
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    pointer = root / f".{LATEST_FILE}.tmp"
    pointer.write_text(final.name)
    os.replace(pointer, root / LATEST_FILE)
    return final


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def find_checkpoint(path: str | Path) -> Path:
    """A checkpoint folder from a run dir, its checkpoints/ folder, or a checkpoint folder itself."""
    path = Path(path)
    if (path / STATE_FILE).exists():
        return path
    for root in (path / CHECKPOINTS_DIR, path):
        pointer = root / LATEST_FILE
        if pointer.exists():
            return root / pointer.read_text().strip()
        steps = sorted(p for p in root.glob("step_*") if (p / STATE_FILE).exists())
        if steps:
            return steps[-1]
    raise FileNotFoundError(f"no checkpoint under {path} (expected {CHECKPOINTS_DIR}/{LATEST_FILE} or {STATE_FILE})")


def load_metadata(path: str | Path) -> dict[str, Any]:
    return json.loads((find_checkpoint(path) / METADATA_FILE).read_text())


def load_state(path: str | Path, template: Any | None = None) -> Any:
    """The saved state restored into `template`'s structure, or as nested dicts without one."""
    data = (find_checkpoint(path) / STATE_FILE).read_bytes()
    if template is None:
        return serialization.msgpack_restore(data)
    return serialization.from_bytes(jax.device_get(template), data)
