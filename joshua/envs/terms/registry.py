"""The term registries and `bind_terms` (the package docstring says how terms are declared).

Its own module so the term modules can register without importing the package `__init__`, which
imports them.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from google.protobuf import json_format

from joshua.config.compile import closest
from joshua.config.errors import ConfigError

KINDS = ("observations", "rewards", "terminations", "resets")
REGISTRY: dict[str, dict[str, Callable[..., Any]]] = {kind: {} for kind in KINDS}
# Terminations that end an episode by time (truncation: the value is bootstrapped, not zeroed).
TRUNCATIONS: set[str] = set()
# Rewards that, where non-zero, are the step's whole reward instead of adding to it (Isaac's death cost).
REPLACES_SUM: set[str] = set()
# Params the env core (not the term function) consumes: weight stays in TermConfig.weight.
_FIXED_ARGS = {"observations": 3, "rewards": 2, "terminations": 2, "resets": 3}


def register(kind: str, name: str | None = None, *, truncation: bool = False, replaces_sum: bool = False) -> Callable:
    """Decorator: `@register("rewards")` makes the function available as a term of that kind."""
    if kind not in REGISTRY:
        raise ValueError(f"unknown term kind {kind!r}; kinds: {', '.join(KINDS)}")

    def wrap(fn: Callable) -> Callable:
        term = name or fn.__name__
        if term in REGISTRY[kind]:
            raise ValueError(f"{kind} term {term!r} is registered twice")
        REGISTRY[kind][term] = fn
        if truncation:
            TRUNCATIONS.add(term)
        if replaces_sum:
            REPLACES_SUM.add(term)
        return fn

    return wrap


@dataclass(frozen=True)
class BoundTerm:
    """One configured term: its registered function with params bound, and its weight."""

    name: str
    fn: Callable[..., Any]
    weight: float
    params: dict[str, Any]
    truncation: bool = False
    replaces_sum: bool = False

    def __call__(self, *args: Any) -> Any:
        return self.fn(*args, **self.params)


def _params(term: Any) -> dict[str, Any]:
    if hasattr(term, "params"):  # TermConfig message
        return json_format.MessageToDict(term.params) if term.HasField("params") else {}
    return dict(term.get("params") or {})


def bind_terms(kind: str, terms: Iterable[Any], path: str) -> list[BoundTerm]:
    """TermConfig messages (or dicts) → BoundTerms; ConfigError names the bad entry and the choices."""
    available = REGISTRY[kind]
    bound = []
    for i, term in enumerate(terms):
        name = term.name if hasattr(term, "name") else term["name"]
        weight = term.weight if hasattr(term, "weight") else float(term.get("weight", 0.0))
        here = f"{path}.{kind}[{i}]"
        if name not in available:
            raise ConfigError(
                f"{here}: unknown {kind[:-1]} term {name!r}{closest(name, list(available))}; "
                f"available: {', '.join(sorted(available))}"
            )
        fn = available[name]
        params = _params(term)
        accepted = list(inspect.signature(fn).parameters)[_FIXED_ARGS[kind] :]
        for key in params:
            if key not in accepted:
                raise ConfigError(
                    f"{here} ({name}): unknown parameter {key!r}{closest(key, accepted)}; "
                    f"accepted: {', '.join(accepted) or 'none'}"
                )
        bound.append(BoundTerm(name, fn, float(weight), params, name in TRUNCATIONS, name in REPLACES_SUM))
    return bound
