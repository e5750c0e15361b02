"""Term registries: a task is a list of named, weighted terms chosen in `conf/task/*.yaml`.

Four kinds, each a small pure JAX function registered under a name (IsaacLab's manager-based
pattern): observations `fn(ctx, data, info, **params) -> (k,)`, rewards `fn(ctx, step, **params) ->
scalar`, terminations `fn(ctx, step, **params) -> bool`, resets `fn(ctx, key, start, **params) ->
start`. Adding a term is one decorated function plus one config line; `bind_terms` turns a
TermConfig list into callables and reports unknown names and parameters with the allowed ones.
"""

# Importing the term modules fills the registries.
from joshua.envs.terms import locomotion, observations, resets, rewards, terminations  # noqa: F401
from joshua.envs.terms.registry import (
    KINDS,
    REGISTRY,
    REPLACES_SUM,
    TRUNCATIONS,
    BoundTerm,
    bind_terms,
    register,
)

__all__ = ["KINDS", "REGISTRY", "REPLACES_SUM", "TRUNCATIONS", "BoundTerm", "bind_terms", "register"]
