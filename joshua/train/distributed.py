"""Multi-process JAX from config: `ai.training.distributed` → `jax.distributed.initialize`, once.

After it, `jax.devices()` lists every process's devices, so `make_mesh()` spans them all and the
one sharded update runs SPMD across hosts: each process feeds its own devices' envs, parameters
stay replicated, gradients are averaged over the whole mesh (NCCL on GPUs, gloo on CPUs).

Which value wins, per argument of `jax.distributed.initialize`:
  1. a non-empty config field (`coordinator_address`, `num_processes` > 0 with `process_id`,
     `local_device_ids`) always;
  2. else JAX's own environment variables (`JAX_COORDINATOR_ADDRESS`, `JAX_LOCAL_DEVICE_IDS`);
  3. else, with `auto_detect: true`, JAX's cluster detection (SLURM, Open MPI, mpi4py, Kubernetes).
Without `auto_detect` the config must name the coordinator and the process count (validation
says so, naming the field), so 2 only fills `local_device_ids` there. Nothing is initialised when
`num_processes` <= 1, `coordinator_address` is empty and `auto_detect` is off: one process with
its local devices (the default).
"""

from __future__ import annotations

import logging

import jax

from joshua.config.errors import ConfigError
from joshua.config.validate import validate_distributed
from joshua.proto import joshua_pb2

log = logging.getLogger(__name__)


def enabled(dist: joshua_pb2.DistributedConfig) -> bool:
    """Whether this config asks for more than one process."""
    return dist.num_processes > 1 or bool(dist.coordinator_address) or dist.auto_detect


def initialize_kwargs(dist: joshua_pb2.DistributedConfig) -> dict:
    """The config as `jax.distributed.initialize` arguments; None leaves a value to JAX's
    environment variables and cluster detection."""
    explicit = dist.num_processes > 0
    kwargs: dict = {
        "coordinator_address": dist.coordinator_address or None,
        "num_processes": int(dist.num_processes) if explicit else None,
        "process_id": int(dist.process_id) if explicit else None,
        "local_device_ids": [int(i) for i in dist.local_device_ids] or None,
    }
    if dist.initialization_timeout_s:
        kwargs["initialization_timeout"] = max(1, round(dist.initialization_timeout_s))
    if not dist.auto_detect:
        kwargs["cluster_detection_method"] = "deactivate"
    return kwargs


def initialize_from_config(training: joshua_pb2.TrainingConfig) -> bool:
    """Join the process group `training.distributed` describes (idempotent: a second call, or a
    call after `jax.distributed.initialize` elsewhere, does nothing). Returns whether this process
    is part of a multi-process run. Must run before anything touches a JAX device."""
    dist = training.distributed
    if jax.distributed.is_initialized():
        return True
    if not enabled(dist):
        return False
    validate_distributed(dist)  # also run by finalize; here for callers that build the message
    kwargs = initialize_kwargs(dist)
    log.info("jax.distributed.initialize(%s)", ", ".join(f"{k}={v!r}" for k, v in kwargs.items()))
    try:
        jax.distributed.initialize(**kwargs)
    except (RuntimeError, ValueError) as err:  # JAX already started its devices; a value JAX could not find
        raise ConfigError(f"ai.training.distributed: jax.distributed.initialize failed: {err}") from err
    log.info("process %d of %d: %d local / %d global devices", jax.process_index(), jax.process_count(),
             jax.local_device_count(), jax.device_count())
    return True


def is_primary() -> bool:
    """True on process 0, the one that writes checkpoints, videos and tracking. Does not start
    JAX's devices in a single-process run (so a torch backend keeps its GPU memory)."""
    return not jax.distributed.is_initialized() or jax.process_index() == 0


def process_0_decides(flag: bool) -> bool:
    """Process 0's `flag` on every process, so that all stop at the same update (a wall-clock
    budget read on each host's own clock would not agree). A collective: every process calls it."""
    if jax.process_count() == 1:
        return flag
    import numpy as np
    from jax.experimental import multihost_utils

    return bool(multihost_utils.broadcast_one_to_all(np.asarray(flag)))
