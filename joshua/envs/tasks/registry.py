"""The task registry: `TaskSpec`, `register_task`, `get_task`.

Its own module so the task modules can register without importing the package `__init__`, which
imports them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax
import mujoco

from joshua.config.compile import closest
from joshua.config.errors import ConfigError
from joshua.envs.context import TaskContext


@dataclass(frozen=True)
class TaskSpec:
    name: str
    default_mjcf: str
    # (mj_model, task params, control dt, episode length) → TaskContext
    build_context: Callable[[mujoco.MjModel, dict[str, Any], float, int], TaskContext]
    # (ctx, data, info) → bool: success at the end of an episode (None: the task has none)
    success: Callable[..., jax.Array] | None = None
    default_solver: dict[str, Any] | None = None
    # Task state carried across the steps of an episode: init_info(ctx) → extra info entries at a
    # start; update_info(ctx, data, info) → info after each physics step, before terms see it.
    init_info: Callable[[TaskContext], dict[str, Any]] | None = None
    update_info: Callable[..., dict[str, Any]] | None = None


TASKS: dict[str, TaskSpec] = {}


def register_task(spec: TaskSpec) -> TaskSpec:
    TASKS[spec.name] = spec
    return spec


def get_task(name: str) -> TaskSpec:
    if name not in TASKS:
        raise ConfigError(
            f"ai.training.task.name: unknown task {name!r}{closest(name, list(TASKS))}; "
            f"available: {', '.join(sorted(TASKS))}"
        )
    return TASKS[name]
