"""MJX environments: a pure-JAX env core (core.py) whose tasks (tasks/) are lists of modular terms
(terms/) chosen and weighted in conf/task/*.yaml. MJCF assets live in assets/."""

from joshua.envs.core import EnvState, MjxEnv, make_env

__all__ = ["EnvState", "MjxEnv", "make_env"]
