"""One default per training setting, declared once (joshua/config/training.py); "unset" and 0 differ."""

from __future__ import annotations

from dataclasses import fields

import pytest
import yaml

from joshua.config import ConfigError, finalize, parse_pbtxt, to_pbtxt
from joshua.config.compose import CONF_DIR, compose_system_config
from joshua.config.training import ACTIVATIONS, SCHEME_OPTIONS, PPOValues

BARE = 'operation_mode: TRAINING\nai { training { task { name: "reach" } ppo { %s } } }\n'


def test_unset_takes_the_default_and_zero_is_a_value():
    unset = finalize(parse_pbtxt(BARE % ""))
    zero = finalize(parse_pbtxt(BARE % "gamma: 0 ent_coef: 0 max_grad_norm: 0 norm_adv: false"))
    assert unset.ai.training.ppo.gamma == 0.99 and zero.ai.training.ppo.gamma == 0.0
    assert unset.ai.training.ppo.max_grad_norm == 0.5 and zero.ai.training.ppo.max_grad_norm == 0.0
    assert unset.ai.training.ppo.norm_adv and not zero.ai.training.ppo.norm_adv
    # the written config holds every value the run uses (not the other scheme's options), and reading
    # it back changes nothing
    brax = finalize(parse_pbtxt(BARE % 'scheme: "brax"'))
    for config, scheme in ((unset, "cleanrl"), (brax, "brax")):
        for f in fields(PPOValues):
            used = SCHEME_OPTIONS.get(f.name, scheme) == scheme
            assert f.name == "hidden_sizes" or config.ai.training.ppo.HasField(f.name) == used, (scheme, f.name)
        assert finalize(parse_pbtxt(to_pbtxt(config))) == config


@pytest.mark.parametrize(("ppo", "message"), [
    ("total_timesteps: 0", "ai.training.ppo.total_timesteps = 0: out of range; allowed >= 1"),
    ("num_envs: 0", "ai.training.ppo.num_envs = 0: out of range; allowed >= 1"),
    ("gamma: 1.5", "ai.training.ppo.gamma = 1.5: out of range; allowed [0, 1]"),
    ("gamma: nan", "ai.training.ppo.gamma = nan: out of range; allowed [0, 1]"),
    ("learning_rate: -3e-4", "ai.training.ppo.learning_rate = -0.0003: out of range; allowed > 0"),
    ("clip_coef: -1", "ai.training.ppo.clip_coef = -1.0: out of range; allowed > 0"),
    ("hidden_sizes: [64, 0]", "ai.training.ppo.hidden_sizes[1] = 0: out of range; allowed >= 1"),
    ('lr_schedule: "adaptve"', "lr_schedule 'adaptve': allowed constant, adaptive (did you mean \"adaptive\"?)"),
    ("min_learning_rate: 0.1 max_learning_rate: 0.01", "min_learning_rate = 0.1 > max_learning_rate = 0.01"),
    ('scheme: "brx"', "ai.training.ppo.scheme 'brx': allowed cleanrl, brax (did you mean \"brax\"?)"),
    ("segment_length: 5", "ai.training.ppo.segment_length is an option of scheme 'brax', and this run's scheme is "
                          "'cleanrl'"),
    ('scheme: "brax" norm_adv_batch: false', "ai.training.ppo.norm_adv_batch is an option of scheme 'cleanrl'"),
])
def test_out_of_range_values_name_the_field_and_the_range(ppo, message):
    with pytest.raises(ConfigError) as err:
        finalize(parse_pbtxt(BARE % ppo))
    assert message in str(err.value)


def test_the_yaml_declares_no_default():
    """conf/algo/ppo.yaml lists the keys (so `algo.x=` needs no `+`) but every value is null."""
    algo = yaml.safe_load((CONF_DIR / "algo" / "ppo.yaml").read_text())["algo"]
    assert set(algo) == {f.name for f in fields(PPOValues)}
    assert all(value is None for value in algo.values())


def test_presets_resolve_the_values_they_always_had():
    ppo = compose_system_config("train", ["task=reach"]).ai.training.ppo
    assert (ppo.num_envs, ppo.total_timesteps, ppo.num_steps, ppo.learning_rate, ppo.gamma, list(ppo.hidden_sizes)) \
        == (2048, 50_000_000, 80, 3e-4, 0.99, [256, 256])
    isaac = compose_system_config("train", ["backend=isaac", "task=ant"]).ai.training.ppo
    assert (isaac.num_envs, isaac.activation, isaac.normalize_observations, isaac.adam_eps) == (4096, "elu", False, 1e-8)


def test_the_network_implements_every_activation_config_accepts():
    from joshua.train.ppo.networks import ACTIVATIONS as IMPLEMENTED

    assert tuple(IMPLEMENTED) == ACTIVATIONS


def test_docs_table_is_generated_from_the_one_declaration():
    from joshua.config.compose import CONF_DIR as conf
    from joshua.config.training import defaults_table

    text = (conf.parent / "docs" / "training.md").read_text()
    embedded = text.split("<!-- defaults:start -->\n", 1)[1].split("<!-- defaults:end -->", 1)[0]
    assert embedded == defaults_table(), "docs/training.md is stale: paste `python -m joshua.config.training`"
