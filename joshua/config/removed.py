"""Settings that no longer exist, with what each did and what replaces it.

A config written before a setting was removed (a Hydra YAML, a `+algo.x=...` override or a saved
`system_config.pbtxt`) fails with a `ConfigError` that says so, instead of protobuf's bare "no field
named". The proto keeps each removed field's number and name `reserved`; a test keeps that list and
this table equal. A Hydra key that was renamed (`MOVED_KEYS`) fails the same way, naming the new key,
from the command line (`check_overrides`), a sweep's parameters or a YAML file (`moved_key_error`).
"""

from __future__ import annotations

from joshua.config.errors import ConfigError

# message full name → {removed field: what it did and what to do now}
REMOVED_FIELDS: dict[str, dict[str, str]] = {
    "joshua.PPOConfig": {
        "stacked_trunks": (
            "it chose how separate actor and critic trunks are held: one stacked MLP (true) or two "
            "modules (false), the same function. The stacked MLP (the default) is now the only layout"
        ),
        "flat_params": (
            "it chose whether the minibatch steps carry the parameters and Adam moments as one flat "
            "vector (true) or as the tree (false), the same update. The flat vector (the default) is "
            "now the only form"
        ),
        "recompute_advantages": (
            "true recomputed the advantages with the current value function before every epoch. "
            "Advantages are now computed once per update from the rollout's values (the default, "
            "CleanRL's scheme, scheme: cleanrl); scheme: brax recomputes them per minibatch"
        ),
        "advantage_form": (
            "it chose the policy advantage, gae or Brax's vtrace. The scheme sets it now: scheme: cleanrl "
            "uses gae, scheme: brax uses vtrace; set algo.scheme instead"
        ),
        "policy_distribution": (
            "it chose the policy, CleanRL's Gaussian or Brax's tanh_normal. The scheme sets it now: "
            "scheme: cleanrl is the Gaussian, scheme: brax the tanh-normal; set algo.scheme instead"
        ),
        "network_init": (
            "it chose the initial weights, orthogonal or Brax's lecun_uniform. The scheme sets them now: "
            "scheme: cleanrl is orthogonal, scheme: brax lecun_uniform; set algo.scheme instead"
        ),
    },
}


# Top-level Hydra keys that were renamed, old → (new, why); the keys under them kept their names.
MOVED_KEYS: dict[str, tuple[str, str]] = {
    "backend": ("algo", "the PPO hyperparameters moved from `backend` to `algo` (algo=ppo | rsl_rl); "
                        "`backend` picks the trainer (backend=mjx | lerobot)"),
}


def moved_key_error(key: str, where: str = "") -> ConfigError | None:
    """The error for a dotted Hydra key under a renamed top-level key (`backend.learning_rate`), or
    None. A bare `backend` (the group choice, `backend=mjx`) is no moved key."""
    head, dot, rest = key.lstrip("+~").partition(".")
    if not dot or head not in MOVED_KEYS:
        return None
    new, why = MOVED_KEYS[head]
    return ConfigError(f"{where}{head}.{rest}: {why}; write {new}.{rest}")


def check_overrides(overrides: list[str], where: str = "") -> None:
    """Hydra overrides (`key=value`, `+key=value`, sweeps `key=a,b`) that name a moved key: ConfigError.
    Checked before Hydra composes, whose own error would only say the key is not in the config."""
    for override in overrides:
        if override.startswith("-"):
            continue
        error = moved_key_error(override.split("=", 1)[0], where)
        if error is not None:
            raise error


def removed_field_error(message_name: str, field: str, where: str) -> ConfigError | None:
    """The error for a removed field (`message_name` full or short, `where` its path or location),
    or None when `field` was never removed from that message."""
    full = message_name if "." in message_name else f"joshua.{message_name}"
    why = REMOVED_FIELDS.get(full, {}).get(field)
    if why is None:
        return None
    return ConfigError(f"{where}: the setting {field!r} was removed; {why}. Delete it from the config.")
