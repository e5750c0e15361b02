"""`algo` holds the PPO hyperparameters (ppo | rsl_rl), `backend` the trainer (mjx | lerobot), and
`backend=isaac` is an alias of `backend=mjx algo=rsl_rl` with the Isaac Lab task ports. The old
spelling of the hyperparameters, `backend.<key>`, fails with a ConfigError naming `algo.<key>` from
every way it can arrive: the command line, a `+` override, a YAML file, a sweep's parameters."""

from __future__ import annotations

import pytest
from omegaconf import OmegaConf

from joshua.config import compile_config, message_to_dict
from joshua.config.compose import compose, compose_system_config
from joshua.config.errors import ConfigError
from joshua.config.sweep_check import MovedKeysCheck


def test_backend_isaac_is_backend_mjx_with_algo_rsl_rl_and_the_isaac_ant():
    alias = compose_system_config("train", ["backend=isaac", "task=ant"])
    spelled_out = compose_system_config("train", ["backend=mjx", "algo=rsl_rl", "task=isaac_ant"])
    assert alias.ai.training.backend == "mjx"  # the trainer that runs
    for config in (alias, spelled_out):
        config.run.output_dir = ""
    assert message_to_dict(alias) == message_to_dict(spelled_out)


def test_algo_picks_the_hyperparameters_and_the_command_line_wins_over_the_alias():
    rsl_rl = compose_system_config("train", ["task=reach", "algo=rsl_rl"]).ai.training
    assert (rsl_rl.backend, rsl_rl.ppo.num_envs, rsl_rl.ppo.lr_schedule) == ("mjx", 4096, "adaptive")
    ppo = compose_system_config("train", ["backend=isaac", "task=reach", "algo=ppo"]).ai.training.ppo
    assert (ppo.num_envs, ppo.lr_schedule) == (2048, "constant")
    assert compose_system_config("train", ["task=reach", "algo.learning_rate=1e-4"]).ai.training.ppo.learning_rate \
        == pytest.approx(1e-4)


def test_per_task_settings_follow_the_algo():
    assert compose_system_config("train", ["task=pick_place"]).ai.training.ppo.scheme == "brax"   # ppo_pick_place
    rsl_rl = compose_system_config("train", ["task=pick_place", "algo=rsl_rl"]).ai.training.ppo
    assert (rsl_rl.scheme, rsl_rl.num_envs) == ("cleanrl", 4096)


def test_lerobot_has_no_ppo_settings():
    training = compose_system_config("train", ["backend=lerobot", "dataset.root=somewhere"]).ai.training
    assert training.backend == "lerobot" and not training.HasField("ppo")


@pytest.mark.parametrize("override", ["backend.learning_rate=1e-4", "+backend.learning_rate=1e-4",
                                      "backend.learning_rate=1e-4,3e-4"])
def test_the_old_override_spelling_names_the_new_key(override):
    with pytest.raises(ConfigError, match=r"backend\.learning_rate: the PPO hyperparameters moved from `backend` "
                                          r"to `algo`.*write algo\.learning_rate"):
        compose_system_config("train", ["task=reach", override])


def test_an_old_yaml_file_names_the_new_key():
    data = OmegaConf.to_container(compose("train", ["task=reach"]), resolve=True)
    data["backend"] = {"gamma": 0.97}  # what an experiment file written for the old layout merges in
    with pytest.raises(ConfigError, match=r"backend\.gamma: .*write algo\.gamma"):
        compile_config(data)


def test_an_old_sweep_parameter_fails_before_the_first_job():
    config = OmegaConf.create({"hydra": {"sweeper": {"params": {"algo.gamma": "choice(0.9)",
                                                                 "backend.ent_coef": "interval(0, 0.01)"}}}})
    with pytest.raises(ConfigError, match=r"hydra\.sweeper\.params: backend\.ent_coef: .*write algo\.ent_coef"):
        MovedKeysCheck().on_multirun_start(config)
    MovedKeysCheck().on_multirun_start(OmegaConf.create({"hydra": {"sweeper": {"params": {"algo.gamma": "x"}}}}))
