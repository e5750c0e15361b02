"""Training settings: every default declared once, every value checked against its allowed range.

The proto gives each training scalar presence (`optional`), so "unset" and 0 are different things.
The defaults live here and nowhere else: `PPOValues` (one field per PPO hyperparameter, CleanRL's
`Args` style), `TRAINING_DEFAULTS` and `LEROBOT_DEFAULTS`. `apply_training_defaults` writes them
into the unset fields (so the run's `system_config.pbtxt` holds every value it used) and
`validate_training` raises a `ConfigError` naming the field and its allowed range or values. This
module imports neither JAX nor torch: a bad setting fails in a second, before anything compiles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

from joshua.config.compile import closest
from joshua.config.errors import ConfigError
from joshua.proto import joshua_pb2

PPO_PATH = "ai.training.ppo"
# The trainers. isaac: the MJX trainer, as runs of `backend=isaac` recorded it before that became an
# alias of backend=mjx algo=rsl_rl (conf/backend/isaac.yaml); their system_config.pbtxt still loads.
BACKENDS = ("mjx", "isaac", "lerobot")
PPO_BACKENDS = ("mjx", "isaac")
VIEWERS = ("none", "video", "live")

# The names each choice accepts. The modules that implement them (joshua/train/ppo) import these, so a
# new activation or schedule is added in one place.
ACTIVATIONS = ("relu", "tanh", "elu", "swish", "gelu")
LR_SCHEDULES = ("constant", "adaptive")
DISTRIBUTIONS = ("gaussian", "tanh_normal")
NETWORK_INITS = ("orthogonal", "lecun_uniform")
ADVANTAGE_FORMS = ("gae", "vtrace")
# A scheme is a whole PPO recipe: its update step (joshua/train/ppo/schemes/) and its policy. cleanrl:
# GAE once over the unroll, single steps shuffled, a Gaussian with a free log std, orthogonal weights
# (CleanRL's ppo_continuous_action.py). brax: the unroll cut into `segment_length`-step segments shuffled
# whole, GAE with vtrace's policy advantage recomputed per minibatch, a tanh-normal with a per-state
# std, lecun_uniform weights (brax/training/agents/ppo).
SCHEMES = ("cleanrl", "brax")
# each scheme's policy: (distribution, initial weights)
SCHEME_POLICY = {"cleanrl": ("gaussian", "orthogonal"), "brax": ("tanh_normal", "lecun_uniform")}
# Options that only one scheme reads: written (and allowed) only under that scheme.
SCHEME_OPTIONS = {"segment_length": "brax", "norm_adv_batch": "cleanrl"}
CLEANRL_OBS_CLIP = 10.0  # CleanRL's ± clip of normalised observations


@dataclass(frozen=True)
class Range:
    """Allowed numbers: [low, high], with open ends where `low_open` / `high_open`."""

    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False

    def contains(self, value: float) -> bool:
        if not math.isfinite(value):
            return False
        above = value > self.low if self.low_open else value >= self.low
        below = value < self.high if self.high_open else value <= self.high
        return above and below

    def __str__(self) -> str:
        if self.high == math.inf:
            return f"{'>' if self.low_open else '>='} {self.low:g}" if self.low > -math.inf else "a finite number"
        left = "(" if self.low_open else "["
        right = ")" if self.high_open else "]"
        return f"{left}{self.low:g}, {self.high:g}{right}"


POSITIVE = Range(0, low_open=True)
NON_NEGATIVE = Range(0)
AT_LEAST_1 = Range(1)
UNIT = Range(0, 1)
FINITE = Range()


def _setting(default: Any, allowed: Range | tuple[str, ...] | None = None, doc: str = "") -> Any:
    return field(default=default, metadata={"allowed": allowed, "doc": doc})


@dataclass(frozen=True)
class PPOValues:
    """Every PPO hyperparameter with its one default and its allowed values (plain Python)."""

    scheme: str = _setting("cleanrl", SCHEMES, "the PPO recipe: CleanRL's (per-step) or Brax's (segments)")
    num_envs: int = _setting(2048, AT_LEAST_1, "parallel environments")
    total_timesteps: int = _setting(50_000_000, AT_LEAST_1, "env steps of the whole run")
    num_steps: int = _setting(80, AT_LEAST_1, "unroll length per env per update (batch = num_envs × num_steps)")
    learning_rate: float = _setting(3e-4, POSITIVE, "Adam step size")
    anneal_lr: bool = _setting(False, doc="decay the rate linearly to 0 over the run")
    gamma: float = _setting(0.99, UNIT, "discount")
    gae_lambda: float = _setting(0.95, UNIT, "GAE λ")
    update_epochs: int = _setting(4, AT_LEAST_1, "passes over each batch")
    num_minibatches: int = _setting(32, AT_LEAST_1, "minibatches per epoch")
    clip_coef: float = _setting(0.2, POSITIVE, "PPO ratio clip ε")
    clip_vloss: bool = _setting(False, doc="clip the value loss as the ratio")
    ent_coef: float = _setting(0.0, NON_NEGATIVE, "entropy bonus weight")
    vf_coef: float = _setting(0.5, NON_NEGATIVE, "value loss weight")
    max_grad_norm: float = _setting(0.5, NON_NEGATIVE, "global gradient-norm clip (0 = none)")
    norm_adv: bool = _setting(True, doc="normalise advantages")
    normalize_observations: bool = _setting(True, doc="running mean/std observation normaliser")
    reward_scale: float = _setting(1.0, POSITIVE, "reward multiplier")
    hidden_sizes: tuple[int, ...] = _setting((256, 256), AT_LEAST_1, "hidden layer widths")
    activation: str = _setting("relu", ACTIVATIONS, "hidden-layer nonlinearity")
    target_kl: float = _setting(0.0, NON_NEGATIVE, "early stop of the epochs at this approx KL (0 = off)")
    init_log_std: float = _setting(0.0, FINITE, "initial log std of the Gaussian policy")
    shared_backbone: bool = _setting(False, doc="actor and critic share the hidden layers")
    eval_envs: int = _setting(0, NON_NEGATIVE, "deterministic evaluation episodes per log (0 = none)")
    lr_schedule: str = _setting("constant", LR_SCHEDULES, "constant, or rsl_rl's KL-adaptive rate")
    desired_kl: float = _setting(0.01, POSITIVE, "adaptive schedule's KL target")
    min_learning_rate: float = _setting(1e-5, POSITIVE, "adaptive schedule's lower bound")
    max_learning_rate: float = _setting(1e-2, POSITIVE, "adaptive schedule's upper bound")
    norm_adv_batch: bool = _setting(False, doc="scheme cleanrl: normalise advantages over the whole batch (rsl_rl)")
    adam_eps: float = _setting(1e-5, POSITIVE, "Adam epsilon")
    segment_length: int = _setting(10, AT_LEAST_1, "scheme brax: steps per segment (Brax's unroll_length)")
    obs_clip: float = _setting(CLEANRL_OBS_CLIP, FINITE, "± clip of normalised observations; <= 0: none")

    def __post_init__(self) -> None:
        check_ppo(self)


# TrainingConfig's and LeRobotTrainingConfig's optional fields: default and allowed range.
TRAINING_DEFAULTS: dict[str, tuple[Any, Range]] = {
    "save_interval": (50, NON_NEGATIVE),
    "log_interval": (5, AT_LEAST_1),
    "max_seconds": (0.0, NON_NEGATIVE),
}
LEROBOT_DEFAULTS: dict[str, tuple[Any, Range]] = {
    "steps": (20000, AT_LEAST_1),
    "batch_size": (8, AT_LEAST_1),
    "log_interval": (100, AT_LEAST_1),
    "save_interval": (5000, AT_LEAST_1),
    "eval_interval": (1000, AT_LEAST_1),
}


def _check_value(name: str, value: Any, allowed: Range | tuple[str, ...] | None, path: str) -> None:
    if allowed is None:
        return
    where = f"{path}.{name}"
    if isinstance(allowed, tuple):
        if value not in allowed:
            raise ConfigError(f"{where} {value!r}: allowed {', '.join(allowed)}{closest(str(value), list(allowed))}")
    elif isinstance(value, tuple):
        if not value:
            raise ConfigError(f"{where} is empty: give at least one layer width (each {allowed})")
        for i, item in enumerate(value):
            if not allowed.contains(item):
                raise ConfigError(f"{where}[{i}] = {item!r}: out of range; allowed {allowed}")
    elif not allowed.contains(value):
        raise ConfigError(f"{where} = {value!r}: out of range; allowed {allowed}")


def check_ppo(values: PPOValues, path: str = PPO_PATH) -> None:
    """Each value in its range, and the combinations the update supports (device-independent part)."""
    for f in fields(PPOValues):
        _check_value(f.name, getattr(values, f.name), f.metadata["allowed"], path)
    v = values
    if v.lr_schedule == "adaptive" and v.anneal_lr:
        raise ConfigError(f"{path}: anneal_lr and lr_schedule 'adaptive' exclude each other")
    if v.min_learning_rate > v.max_learning_rate:
        raise ConfigError(f"{path}.min_learning_rate = {v.min_learning_rate:g} > max_learning_rate = "
                          f"{v.max_learning_rate:g}; allowed: min_learning_rate <= max_learning_rate")
    if v.scheme == "brax" and v.num_steps % v.segment_length:
        raise ConfigError(f"{path}.segment_length = {v.segment_length} must divide num_steps = {v.num_steps} "
                          f"(allowed: a divisor of {v.num_steps})")
    if v.scheme == "brax" and v.norm_adv_batch:
        raise ConfigError(f"{path}: norm_adv_batch needs advantages before the epochs; scheme 'brax' "
                          "recomputes them per minibatch (allowed with scheme cleanrl)")
    check_minibatches(v, 1, path)


def check_minibatches(values: PPOValues, devices: int, path: str = PPO_PATH) -> None:
    """num_envs splits over the devices, and each device's batch splits into num_minibatches."""
    v = values
    if v.num_envs % devices:
        raise ConfigError(f"{path}.num_envs = {v.num_envs} must be divisible by the {devices} devices "
                          f"(allowed: a multiple of {devices})")
    segments = v.scheme == "brax"
    units = v.num_steps // v.segment_length if segments else v.num_steps
    local_batch = v.num_envs // devices * units
    if local_batch % v.num_minibatches:
        unit = "num_steps / segment_length" if segments else "num_steps"
        on = f" / {devices} devices" if devices > 1 else ""
        raise ConfigError(f"{path}.num_minibatches = {v.num_minibatches} must divide num_envs{on} × {unit} = "
                          f"{local_batch} (allowed: a divisor of {local_batch})")


def scheme_of(ppo: joshua_pb2.PPOConfig) -> str:
    return ppo.scheme if ppo.HasField("scheme") else PPOValues.scheme


def check_scheme_options(ppo: joshua_pb2.PPOConfig, path: str = PPO_PATH) -> None:
    """An option of one scheme set under the other is a mistake (it would be ignored): name both."""
    scheme = scheme_of(ppo)
    for name, owner in SCHEME_OPTIONS.items():
        if owner != scheme and ppo.HasField(name):
            raise ConfigError(f"{path}.{name} is an option of scheme {owner!r}, and this run's scheme is "
                              f"{scheme!r}: set scheme {owner!r} (algo.scheme={owner}) or delete {name}")


def ppo_values_from_message(ppo: joshua_pb2.PPOConfig, cls: type = PPOValues) -> Any:
    """PPOConfig → `cls` (PPOValues or a subclass): set fields as written, unset ones the default."""
    values = {}
    for f in fields(cls):
        if f.name == "hidden_sizes":
            if ppo.hidden_sizes:
                values["hidden_sizes"] = tuple(int(x) for x in ppo.hidden_sizes)
        elif ppo.HasField(f.name):
            values[f.name] = getattr(ppo, f.name)
    return cls(**values)


def _fill(message: Any, defaults: dict[str, tuple[Any, Range]]) -> None:
    for name, (default, _) in defaults.items():
        if not message.HasField(name):
            setattr(message, name, default)


def apply_training_defaults(config: joshua_pb2.SystemConfig) -> joshua_pb2.SystemConfig:
    """Write every default into the unset training fields (in place); idempotent."""
    if config.operation_mode != joshua_pb2.TRAINING:
        return config
    tc = config.ai.training
    backend = tc.backend or "mjx"
    if not tc.backend:
        tc.backend = backend
    _fill(tc, TRAINING_DEFAULTS)
    if backend in PPO_BACKENDS:
        # Written field by field (ppo_values_from_message would raise on a bad value before
        # validate_training can name it with the same message); another scheme's options stay unset.
        scheme = scheme_of(tc.ppo)
        for f in fields(PPOValues):
            if SCHEME_OPTIONS.get(f.name, scheme) != scheme:
                continue
            if f.name == "hidden_sizes":
                if not tc.ppo.hidden_sizes:
                    tc.ppo.hidden_sizes.extend(f.default)
            elif not tc.ppo.HasField(f.name):
                setattr(tc.ppo, f.name, f.default)
    if backend == "lerobot":
        _fill(tc.lerobot, LEROBOT_DEFAULTS)
    return config


def _check_message(message: Any, defaults: dict[str, tuple[Any, Range]], path: str) -> None:
    for name, (_, allowed) in defaults.items():
        if message.HasField(name):
            _check_value(name, getattr(message, name), allowed, path)


def validate_training(config: joshua_pb2.SystemConfig) -> None:
    """TRAINING: backend, viewer, task, every PPO / LeRobot value in range (ConfigError otherwise)."""
    if config.operation_mode != joshua_pb2.TRAINING:
        return
    tc = config.ai.training
    backend = tc.backend or "mjx"
    if backend not in BACKENDS:
        raise ConfigError(f"ai.training.backend = {backend!r}: not supported{closest(backend, list(BACKENDS))}; "
                          f"allowed: {', '.join(BACKENDS)}")
    viewer = tc.viewer or "none"
    if viewer not in VIEWERS:
        raise ConfigError(f"ai.training.viewer = {viewer!r}: allowed: {', '.join(VIEWERS)}")
    _check_message(tc, TRAINING_DEFAULTS, "ai.training")
    if tc.HasField("video_steps"):
        _check_value("video_steps", tc.video_steps, AT_LEAST_1, "ai.training")
    if backend in PPO_BACKENDS:
        if not tc.task.name:
            raise ConfigError("ai.training.task.name is required (e.g. task=reach)")
        check_scheme_options(tc.ppo)
        ppo_values_from_message(tc.ppo)  # PPOValues.__post_init__ checks every value and combination
    if backend == "lerobot":
        _check_message(tc.lerobot, LEROBOT_DEFAULTS, "ai.training.lerobot")


def defaults_table() -> str:
    """The Markdown table of every PPO setting, its default and its allowed values (docs/training.md
    embeds it; a test keeps the two equal)."""
    lines = ["| setting | default | allowed | meaning |", "| --- | --- | --- | --- |"]
    for f in fields(PPOValues):
        allowed = f.metadata["allowed"]
        if isinstance(allowed, tuple):
            allowed_text = ", ".join(allowed)
        elif allowed is None:
            allowed_text = "true, false"
        else:
            allowed_text = str(allowed) + (" (each)" if f.name == "hidden_sizes" else "")
        default = list(f.default) if isinstance(f.default, tuple) else f.default
        default_text = str(default).lower() if isinstance(default, bool) else f"{default}"
        lines.append(f"| `algo.{f.name}` | {default_text} | {allowed_text} | {f.metadata['doc']} |")
    for name, (default, allowed) in TRAINING_DEFAULTS.items():
        lines.append(f"| `ai.training.{name}` | {default} | {allowed} | |")
    for name, (default, allowed) in LEROBOT_DEFAULTS.items():
        lines.append(f"| `ai.training.lerobot.{name}` | {default} | {allowed} | |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(defaults_table(), end="")
