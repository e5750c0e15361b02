"""Task registry: a task names its MJCF, how its context is built (robot joints, points, action
mapping, start state) and what counts as success. Its terms come from config (conf/task/*.yaml)."""

# Importing the task modules fills the registry.
from joshua.envs.tasks import ant, isaac_ant, pick_place, reach, trileg  # noqa: F401
from joshua.envs.tasks.registry import TASKS, TaskSpec, get_task, register_task

__all__ = ["TASKS", "TaskSpec", "get_task", "register_task"]
