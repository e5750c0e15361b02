"""Checkpoints: `state.msgpack` (params, optimiser state, normaliser, RNG key, step counters;
flax.serialization) + `metadata.json` (task, observation/action spec, normaliser stats, network,
step, full config), one folder per save under `<run>/checkpoints/`, and a `latest` pointer.
With evaluation on, `<run>/checkpoints/best/` holds the state whose deterministic evaluation
returned most so far (its `metadata.json` has the `eval` metrics): a late collapse of the policy
does not lose the best one. `latest` (what `resume=` continues) never points at it.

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
BEST_DIR = "best"


def save_checkpoint(run_dir: str | Path, state: Any, metadata: dict[str, Any], name: str | None = None) -> Path:
    """Write `<run_dir>/checkpoints/step_<env steps>/` and point `latest` at it; with `name` (`best`),
    write `<run_dir>/checkpoints/<name>/` instead and leave `latest` alone."""
    root = Path(run_dir) / CHECKPOINTS_DIR
    root.mkdir(parents=True, exist_ok=True)
    host = jax.device_get(state)
    step = int(host.env_steps)
    final = root / (name or f"step_{step:012d}")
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
    if name:
        return final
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


def best_checkpoint_dir(run_dir: str | Path) -> Path:
    return Path(run_dir) / CHECKPOINTS_DIR / BEST_DIR


def best_eval_return(run_dir: str | Path) -> float:
    """The eval return of `<run_dir>/checkpoints/best/`, or −inf where there is none yet (so a run
    that continues in the same folder keeps a better earlier state)."""
    best = best_checkpoint_dir(run_dir)
    if not (best / STATE_FILE).exists():
        return float("-inf")
    return float(load_metadata(best).get("eval", {}).get("eval/episode_return", float("-inf")))


def load_metadata(path: str | Path) -> dict[str, Any]:
    return json.loads((find_checkpoint(path) / METADATA_FILE).read_text())


def load_state(path: str | Path, template: Any | None = None) -> Any:
    """The saved state restored into `template`'s structure, or as nested dicts without one."""
    data = (find_checkpoint(path) / STATE_FILE).read_bytes()
    if template is None:
        return serialization.msgpack_restore(data)
    return serialization.from_bytes(jax.device_get(template), data)
