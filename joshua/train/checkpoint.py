"""Checkpoints: `state.msgpack` (params, optimiser state, normaliser, RNG key, step counters;
flax.serialization) + `metadata.json` (task, observation/action spec, normaliser stats, network,
step, full config), one folder per save under `<run>/checkpoints/`, and a `latest` pointer.
With evaluation on, `<run>/checkpoints/best/` holds the state whose deterministic evaluation
returned most so far (its `metadata.json` has the `eval` metrics): a late collapse of the policy
does not lose the best one. `latest` (what `resume=` continues) never points at it.

A folder is written under a temporary name and renamed into place, and `latest` is replaced
atomically, so a run killed mid-save still resumes from the previous complete checkpoint; the
next save removes the `.tmp_*` folder such a kill leaves. Reading is as forgiving as it is safe:
`latest` naming a deleted or half-written step, or a step whose `state.msgpack` does not decode,
falls back to the newest step that loads, with a warning naming what was skipped; a folder with no
loadable checkpoint at all is a `CheckpointError` naming the folder or file.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import numpy as np
from flax import serialization

from joshua.config.errors import ConfigError

log = logging.getLogger(__name__)

STATE_FILE = "state.msgpack"
METADATA_FILE = "metadata.json"
LATEST_FILE = "latest"
CHECKPOINTS_DIR = "checkpoints"
BEST_DIR = "best"
TMP_PREFIX = ".tmp_"


class CheckpointError(ConfigError, FileNotFoundError):
    """No loadable checkpoint where one was asked for; the message names the folder or file."""


def save_checkpoint(run_dir: str | Path, state: Any, metadata: dict[str, Any], name: str | None = None) -> Path:
    """Write `<run_dir>/checkpoints/step_<env steps>/` and point `latest` at it; with `name` (`best`),
    write `<run_dir>/checkpoints/<name>/` instead and leave `latest` alone."""
    root = Path(run_dir) / CHECKPOINTS_DIR
    root.mkdir(parents=True, exist_ok=True)
    host = jax.device_get(state)
    step = int(host.env_steps)
    final = root / (name or f"step_{step:012d}")
    for leftover in root.glob(f"{TMP_PREFIX}*"):  # a save killed half-way (this run's or an earlier one's)
        if leftover.is_dir():
            shutil.rmtree(leftover, ignore_errors=True)
    tmp = root / f"{TMP_PREFIX}{final.name}_{os.getpid()}"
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


def _complete(folder: Path) -> bool:
    return (folder / STATE_FILE).is_file() and (folder / METADATA_FILE).is_file()


def checkpoint_candidates(path: str | Path) -> list[Path]:
    """The checkpoint folders `path` may mean, most preferred first: the folder itself when it is one;
    else `latest`'s target, then every complete step_* folder, newest first."""
    path = Path(path)
    if (path / STATE_FILE).exists():
        return [path]
    for root in (path / CHECKPOINTS_DIR, path):
        steps = sorted((p for p in root.glob("step_*") if _complete(p)), reverse=True)
        pointer = root / LATEST_FILE
        if pointer.exists():
            target = root / pointer.read_text().strip()
            if _complete(target):
                return [target, *(s for s in steps if s != target)]
            if steps:
                log.warning("%s names %s, which is missing or incomplete; using the newest complete checkpoint %s",
                            pointer, target.name, steps[0])
        if steps:
            return steps
    return []


def find_checkpoint(path: str | Path) -> Path:
    """A checkpoint folder from a run dir, its checkpoints/ folder, or a checkpoint folder itself."""
    candidates = checkpoint_candidates(path)
    if not candidates:
        raise CheckpointError(f"no checkpoint under {path} (expected {CHECKPOINTS_DIR}/{LATEST_FILE} or "
                              f"{CHECKPOINTS_DIR}/step_*/{STATE_FILE} with its {METADATA_FILE})")
    return candidates[0]


def load_checkpoint(path: str | Path, template: Any, check: Callable[[dict[str, Any]], None] | None = None
                    ) -> tuple[Path, Any, dict[str, Any]]:
    """(folder, state restored into `template`'s structure, metadata) of the newest checkpoint under
    `path` that loads; an unreadable one is skipped with a warning naming its file. `check` sees each
    metadata before its state is restored; what it raises (a checkpoint of another task or network)
    is not damage, so it propagates instead of falling back to an older step."""
    candidates = checkpoint_candidates(path)
    if not candidates:
        find_checkpoint(path)  # raises, naming the folder
    errors = []
    for folder in candidates:
        file = folder / METADATA_FILE
        try:
            metadata = json.loads(file.read_text())
            if check is not None:
                check(metadata)
            file = folder / STATE_FILE
            state = serialization.from_bytes(jax.device_get(template), file.read_bytes())
        except ConfigError:
            raise
        except Exception as err:  # msgpack and flax raise several types on damaged bytes
            errors.append(f"{file}: {type(err).__name__}: {err}")
            if len(candidates) > 1:
                log.warning("cannot load %s (%s: %s); trying an older checkpoint", file, type(err).__name__, err)
            continue
        return folder, state, metadata
    raise CheckpointError(f"no loadable checkpoint under {path}: " + "; ".join(errors))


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
    file = find_checkpoint(path) / METADATA_FILE
    try:
        return json.loads(file.read_text())
    except (OSError, ValueError) as err:
        raise CheckpointError(f"{file}: unreadable checkpoint metadata ({err})") from err


def load_state(path: str | Path, template: Any | None = None) -> Any:
    """The saved state restored into `template`'s structure, or as nested dicts without one."""
    file = find_checkpoint(path) / STATE_FILE
    data = file.read_bytes()
    try:
        if template is None:
            return serialization.msgpack_restore(data)
        return serialization.from_bytes(jax.device_get(template), data)
    except Exception as err:  # msgpack and flax raise several types on damaged bytes
        raise CheckpointError(f"{file}: cannot restore the checkpoint state ({type(err).__name__}: {err})") from err
