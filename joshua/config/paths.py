"""Paths a run reads and writes, checked before anything heavy loads.

Run dirs: a run never writes into a folder that holds another run (its system_config.pbtxt,
checkpoints, summary.json) unless it continues that run (`ai.training.resume` inside it). A run
started from a .pbtxt gets a fresh dir: the `run.output_dir` recorded in the file says where the
run it came from went, not where this one should go.

Checkpoints: the folders `ai.model.checkpoint`, `ai.training.resume` and
`ai.training.lerobot.policy.path` name must exist (or be a hub id in the local HF cache) before a
model class imports torch or a trainer compiles, so a typo costs a second, not half a minute.
"""

from __future__ import annotations

import re
import time
from pathlib import Path

from joshua.config.errors import ConfigError
from joshua.proto import joshua_pb2

# What Hydra itself puts into a fresh run dir before the job starts.
_HYDRA_ENTRIES = (".hydra",)
_HUB_ID = re.compile(r"^[A-Za-z0-9][\w.-]*/[\w.-]+$")
PRETRAINED_MODEL_DIR = "pretrained_model"


def holds_run(path: str | Path) -> bool:
    """True when `path` has anything in it beyond Hydra's own `.hydra/` and job log."""
    path = Path(path)
    if not path.is_dir():
        return path.exists()
    return any(entry.name not in _HYDRA_ENTRIES and entry.suffix != ".log" for entry in path.iterdir())


def _contains(parent: Path, child: Path) -> bool:
    parent, child = parent.resolve(), child.resolve()
    return child == parent or parent in child.parents


def continues(config: joshua_pb2.SystemConfig, run_dir: str | Path) -> bool:
    """The run explicitly continues the one in `run_dir` (`resume=` points into it)."""
    resume = config.ai.training.resume if config.operation_mode == joshua_pb2.TRAINING else ""
    return bool(resume) and _contains(Path(run_dir), Path(resume).expanduser())


def fresh_run_dir(name: str, root: str | Path = "outputs") -> Path:
    """`<root>/<name>/<timestamp>`, with a suffix when a run of the same second is there already."""
    base = Path(root) / name / time.strftime("%Y-%m-%d_%H-%M-%S")
    candidate, n = base, 1
    while holds_run(candidate):
        candidate, n = base.with_name(f"{base.name}_{n}"), n + 1
    return candidate


def check_run_dirs(config: joshua_pb2.SystemConfig, output_dir: str | Path) -> None:
    """ConfigError when the run would write into another run's folder."""
    dirs = {"run.output_dir": Path(output_dir)}
    if config.operation_mode == joshua_pb2.TRAINING and config.ai.training.output_dir:
        dirs["ai.training.output_dir"] = Path(config.ai.training.output_dir)
    for field, path in dirs.items():
        if holds_run(path) and not continues(config, path):
            raise ConfigError(
                f"{field} {str(path)!r} already holds a run (it is not empty); a run never overwrites another: "
                f"pick a new folder, or continue that run with resume={path}"
            )


def _has_pretrained(path: Path) -> bool:
    return any((p / "config.json").is_file()
               for p in (path, path / PRETRAINED_MODEL_DIR, path / "checkpoints" / "last" / PRETRAINED_MODEL_DIR))


def _in_hf_cache(repo_id: str) -> bool:
    try:
        from huggingface_hub import try_to_load_from_cache
    except ImportError:
        return False
    return isinstance(try_to_load_from_cache(repo_id, "config.json"), str)


def _build_hint(value: str, model_type: int) -> str:
    """How to get the missing local checkpoint: for SmolVLA, the offline builder of a tiny one."""
    if model_type != joshua_pb2.SMOL_VLA or _HUB_ID.match(value):
        return ""
    path = Path(value)
    out = path.parent if path.name == PRETRAINED_MODEL_DIR else path
    return (f"; build a tiny random-weight one with `python -m joshua.tools.tiny_smolvla {out} "
            "--cameras camera1,camera2`, or point it at lerobot-train's checkpoints/last/pretrained_model")


def _check_pretrained(value: str, field: str, what: str, model_type: int = 0) -> None:
    path = Path(value).expanduser()
    if _has_pretrained(path):
        return
    if not path.exists() and _HUB_ID.match(value) and _in_hf_cache(value):
        return
    if path.exists():
        raise ConfigError(f"{field} {value!r}: no config.json in {path}, {path}/{PRETRAINED_MODEL_DIR} or "
                          f"{path}/checkpoints/last/{PRETRAINED_MODEL_DIR}; expected {what}")
    raise ConfigError(f"{field} {value!r}: no such folder, and not a hub id in the local HF cache (nothing is "
                      f"downloaded at run time); expected {what}{_build_hint(value, model_type)}")


def _check_ppo_checkpoint(value: str, field: str) -> None:
    path = Path(value).expanduser()
    if not path.exists():
        raise ConfigError(f"{field} {value!r}: no such folder; expected a train.py run dir or one of its "
                          "checkpoints/step_* folders")
    if not ((path / "state.msgpack").is_file() or any(path.glob("checkpoints/step_*/state.msgpack"))
            or any(path.glob("step_*/state.msgpack"))):
        raise ConfigError(f"{field} {value!r}: no checkpoint in it (no state.msgpack in {path} or "
                          f"{path}/checkpoints/step_*); expected a train.py run dir or checkpoint folder")


def check_checkpoint_paths(config: joshua_pb2.SystemConfig) -> None:
    """ConfigError naming the field when a checkpoint the run would load is not there."""
    if config.operation_mode in (joshua_pb2.AI_INFERENCE, joshua_pb2.EVALUATION) and config.ai.HasField("model"):
        model = config.ai.model
        if model.type in (joshua_pb2.SMOL_VLA, joshua_pb2.ACT) and model.checkpoint:
            _check_pretrained(model.checkpoint, "ai.model.checkpoint",
                              "a pretrained_model folder (lerobot-train's checkpoints/last/pretrained_model)",
                              model.type)
        elif model.type == joshua_pb2.PPO_POLICY:
            if not model.checkpoint:
                raise ConfigError("ai.model.checkpoint is required for PPO_POLICY (a train.py run dir or "
                                  "checkpoint dir)")
            _check_ppo_checkpoint(model.checkpoint, "ai.model.checkpoint")
    if config.operation_mode == joshua_pb2.TRAINING:
        tc = config.ai.training
        if tc.resume and not Path(tc.resume).expanduser().exists():
            raise ConfigError(f"ai.training.resume {tc.resume!r}: no such folder; expected a run dir or "
                              "checkpoint folder to continue from")
        if tc.backend == "lerobot" and tc.lerobot.policy.path and not tc.resume:
            _check_pretrained(tc.lerobot.policy.path, "ai.training.lerobot.policy.path",
                              "a policy checkpoint folder, or policy.path='' to train from scratch")


def check_devices(config: joshua_pb2.SystemConfig) -> None:
    """ConfigError when a `cuda` device is named where torch sees no GPU (or not that many): a clear
    line before anything starts, instead of a CUDA traceback after the model loaded half-way."""
    fields = []
    if config.operation_mode in (joshua_pb2.AI_INFERENCE, joshua_pb2.EVALUATION) and config.ai.HasField("model"):
        fields.append(("ai.model.device", config.ai.model.device))
    if config.operation_mode == joshua_pb2.TRAINING and config.ai.training.backend == "lerobot":
        fields.append(("ai.training.lerobot.device", config.ai.training.lerobot.device))
    wanted = [(field, device) for field, device in fields if device.startswith("cuda")]
    if not wanted:
        return
    try:
        import torch
    except ImportError:
        count = 0
    else:
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
    for field, device in wanted:
        index = int(device.partition(":")[2] or 0) if device.partition(":")[2].isdigit() else 0
        if count == 0:
            raise ConfigError(f"{field} {device!r}: torch sees no CUDA GPU on this machine; use "
                              f"{field}=cpu, or auto (cuda:0 where a GPU is, else cpu)")
        if index >= count:
            raise ConfigError(f"{field} {device!r}: torch sees {count} CUDA GPU(s) (cuda:0..cuda:{count - 1})")


def check_endpoints(config: joshua_pb2.SystemConfig, timeout_s: float = 1.0) -> None:
    """ConfigError when the S3-compatible endpoint a recording uploads to has nothing listening, so
    the run says so before it records, not as "Unable to locate credentials" after every episode."""
    import socket
    from urllib.parse import urlsplit

    store = config.ai.data_store
    if config.operation_mode != joshua_pb2.DATA_COLLECTION or store.storage.type != store.storage.CLOUD:
        return
    for key in ("client_kwargs.endpoint_url", "endpoint_url"):
        url = store.storage.options.get(key, "")
        if not url:
            continue
        parts = urlsplit(url)
        port = parts.port or (443 if parts.scheme == "https" else 80)
        try:
            socket.create_connection((parts.hostname or "", port), timeout=timeout_s).close()
        except OSError as err:
            raise ConfigError(
                f"ai.data_store.storage.options {key} {url!r}: nothing listens at {parts.hostname}:{port} "
                f"({err.strerror or err}); start the S3 server (e.g. MinIO) there, or drop the option to use AWS S3"
            ) from None
