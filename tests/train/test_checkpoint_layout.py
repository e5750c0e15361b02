"""The parameter and optimizer-state layout checkpoints are saved in: the stacked actor/critic
trunks and the optimizer state over one flat parameter vector. The checkpoints kept in the repository
restore into the state this trainer builds; one in an older layout is refused with a message that
says so, before any weight is read."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import jax
import jax.numpy as jnp
import pytest
from flax import serialization
from jax.flatten_util import ravel_pytree

from joshua.config.errors import ConfigError
from joshua.train import checkpoint as ckpt
from joshua.train.ppo.networks import ActorCritic, Normalizer
from joshua.train.ppo.update import PPOSettings, TrainState, make_optimizer
from joshua.train.trainer import check_resumable

REPO_ROOT = Path(__file__).resolve().parents[2]
KEPT = [REPO_ROOT / "docs" / "results" / "pick_place_policy"]


def settings_of(metadata: dict) -> PPOSettings:
    names = {f.name for f in fields(PPOSettings)}
    values = {k: v for k, v in metadata["ppo"].items() if k in names}
    values["hidden_sizes"] = tuple(values["hidden_sizes"])
    if "scheme" not in values:  # written before `scheme`: segment_length > 0 was Brax's scheme, 0 CleanRL's
        values["scheme"] = "brax" if values.get("segment_length") else "cleanrl"
        if not values.get("segment_length"):
            values.pop("segment_length", None)
    return PPOSettings(**values)


@pytest.mark.parametrize("folder", KEPT, ids=lambda p: p.name)
def test_the_repositorys_checkpoints_restore_into_this_trainers_state(folder):
    meta = ckpt.load_metadata(folder)
    cfg = settings_of(meta)
    check_resumable(meta, cfg, str(folder))
    params = ActorCritic.from_metadata(meta["action_size"], meta["network"]).init(
        jax.random.PRNGKey(0), jnp.zeros((1, meta["observation_size"])))
    template = TrainState(params=params, opt_state=make_optimizer(cfg).init(ravel_pytree(params)[0]),
                          normalizer=Normalizer.create(meta["observation_size"]), key=jax.random.PRNGKey(0),
                          env_steps=jnp.zeros((), jnp.int32), update=jnp.zeros((), jnp.int32))
    state = serialization.from_bytes(template, (folder / ckpt.STATE_FILE).read_bytes())
    assert jax.tree.structure(state) == jax.tree.structure(template)
    for a, b in zip(jax.tree.leaves(state), jax.tree.leaves(template), strict=True):
        assert a.shape == b.shape


def test_an_older_layout_is_refused_by_name():
    meta = ckpt.load_metadata(KEPT[0])
    cfg = settings_of(meta)
    # written before the stacked layout was the only one: two modules, and the metadata says so
    two_modules = {**meta, "network": {**meta["network"], "stacked_trunks": False},
                   "ppo": {**meta["ppo"], "stacked_trunks": False}}
    predating = {**meta, "network": {k: v for k, v in meta["network"].items() if k != "stacked_trunks"},
                 "ppo": {k: v for k, v in meta["ppo"].items() if k != "stacked_trunks"}}
    with pytest.raises(ConfigError, match="trunks as two modules .* the trunks are one stacked MLP now"):
        check_resumable(two_modules, cfg, "old_run")
    with pytest.raises(ConfigError, match="lacks stacked_trunks: true"):
        check_resumable(predating, cfg, "old_run")
    with pytest.raises(ValueError, match="trunks as two modules"):
        ActorCritic.from_metadata(meta["action_size"], two_modules["network"])
    per_leaf = {**meta, "ppo": {**meta["ppo"], "flat_params": False}}
    with pytest.raises(ConfigError, match="optimizer state per parameter .* over one flat parameter vector now"):
        check_resumable(per_leaf, cfg, "old_run")
    shared = {**two_modules["network"], "shared_backbone": True}  # one trunk: never stacked, still built
    assert ActorCritic.from_metadata(meta["action_size"], shared).shared_backbone
