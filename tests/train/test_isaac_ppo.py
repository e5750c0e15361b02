"""backend=isaac: rsl_rl's PPO settings and adaptive learning rate; short real runs of both ported
tasks under both backends (CPU, tiny), and a resume that keeps the adapted rate."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from joshua.config.compose import compose_system_config
from joshua.train import checkpoint as ckpt
from joshua.train.ppo.networks import gaussian_kl
from joshua.train.ppo.schedule import (
    adaptive_learning_rate,
    current_learning_rate,
    injectable_adam,
    with_learning_rate,
)
from joshua.train.ppo.update import PPOSettings
from joshua.train.trainer import ppo_settings, run_training


def test_adaptive_learning_rate_rule():
    lr = jnp.asarray(1e-3)
    assert float(adaptive_learning_rate(lr, jnp.asarray(0.03), 0.01)) == pytest.approx(1e-3 / 1.5)   # > 2·desired
    assert float(adaptive_learning_rate(lr, jnp.asarray(0.004), 0.01)) == pytest.approx(1.5e-3)      # < desired/2
    assert float(adaptive_learning_rate(lr, jnp.asarray(0.01), 0.01)) == pytest.approx(1e-3)         # in band
    assert float(adaptive_learning_rate(lr, jnp.asarray(0.0), 0.01)) == pytest.approx(1e-3)          # kl 0: kept
    assert float(adaptive_learning_rate(jnp.asarray(1.2e-5), jnp.asarray(1.0), 0.01)) == pytest.approx(1e-5)
    assert float(adaptive_learning_rate(jnp.asarray(8e-3), jnp.asarray(1e-4), 0.01)) == pytest.approx(1e-2)


def test_gaussian_kl_hand_computed():
    # KL(N(0,1) ‖ N(1,2²)) = log 2 + (1 + 1)/(2·4) − 1/2; two dims sum
    old_mean, old_log_std = jnp.zeros((1, 2)), jnp.zeros((1, 2))
    mean, log_std = jnp.array([[1.0, 0.0]]), jnp.log(jnp.array([[2.0, 1.0]]))
    assert float(gaussian_kl(old_mean, old_log_std, mean, log_std)[0]) == pytest.approx(np.log(2) + 0.25 - 0.5, rel=1e-6)
    assert float(gaussian_kl(mean, log_std, mean, log_std)[0]) == pytest.approx(0.0, abs=1e-7)


def test_learning_rate_lives_in_the_optimizer_state():
    opt = injectable_adam(1e-3, 1e-8, 1.0)
    params = {"w": jnp.ones(3)}
    state = with_learning_rate(opt.init(params), 0.5)
    assert float(current_learning_rate(state)) == pytest.approx(0.5)
    updates, _ = opt.update({"w": jnp.array([1.0, -2.0, 3.0])}, state, params)
    np.testing.assert_allclose(np.asarray(optax.apply_updates(params, updates)["w"]), [0.5, 1.5, 0.5], atol=1e-4)


def test_isaac_backend_is_rsl_rl_ant_settings():
    cfg = ppo_settings(compose_system_config("train", ["backend=isaac", "task=ant"]).ai.training.ppo)
    assert cfg.hidden_sizes == (400, 200, 100) and cfg.activation == "elu" and not cfg.shared_backbone
    assert (cfg.num_steps, cfg.update_epochs, cfg.num_minibatches, cfg.num_envs) == (32, 5, 4, 4096)
    assert cfg.lr_schedule == "adaptive" and cfg.desired_kl == 0.01 and cfg.learning_rate == 5e-4
    assert (cfg.min_learning_rate, cfg.max_learning_rate) == (1e-5, 1e-2)
    assert cfg.ent_coef == 0.0 and cfg.clip_vloss and cfg.clip_coef == 0.2 and cfg.vf_coef == 2.0
    assert cfg.max_grad_norm == 1.0 and cfg.gamma == 0.99 and cfg.gae_lambda == 0.95
    assert cfg.norm_adv and cfg.norm_adv_batch and not cfg.normalize_observations and cfg.init_log_std == 0.0
    assert cfg.adam_eps == 1e-8
    mjx_cfg = ppo_settings(compose_system_config("train", ["task=ant"]).ai.training.ppo)
    assert mjx_cfg.lr_schedule == "constant" and mjx_cfg.adam_eps == 1e-5 and not mjx_cfg.norm_adv_batch
    with pytest.raises(ValueError, match="ai.training.ppo.lr_schedule 'adaptve'"):
        PPOSettings(lr_schedule="adaptve")
    with pytest.raises(ValueError, match="anneal_lr and lr_schedule 'adaptive'"):
        PPOSettings(lr_schedule="adaptive", anneal_lr=True)


TINY = ["algo.num_envs=8", "algo.num_steps=8", "algo.num_minibatches=2", "algo.update_epochs=2",
        "ai.training.task.episode_length=12", "ai.training.log_interval=1", "ai.training.save_interval=0",
        "tracking=none"]


@pytest.mark.slow
@pytest.mark.parametrize("backend,task", [("isaac", "ant"), ("isaac", "trileg"), ("mjx", "isaac_ant"), ("mjx", "trileg")])
def test_short_training_run(backend, task, tmp_path):
    config = compose_system_config("train", TINY + [f"backend={backend}", f"task={task}",
                                                    "algo.total_timesteps=192", f"ai.training.output_dir={tmp_path}"])
    result = run_training(config)
    assert result.env_steps == 192 and len(result.history) == 3
    expected_task = "trileg" if task == "trileg" else "isaac_ant"
    meta = ckpt.load_metadata(tmp_path)
    assert meta["task"] == expected_task and meta["action_limit"] == pytest.approx(4.0)
    assert meta["network"]["hidden_sizes"] == ([400, 200, 100] if backend == "isaac" else [256, 256])
    last = result.history[-1]
    assert all(np.isfinite(h["loss/value"]) for h in result.history)
    assert last["episodes"] >= 8 and np.isfinite(last["episode_return"])
    lrs = [h["learning_rate"] for h in result.history]
    if backend == "isaac":   # the adaptive rate moved by factors of 1.5 from 5e-4, within its bounds
        assert "loss/kl" in last and any(abs(lr - 5e-4) > 1e-9 for lr in lrs)
        assert all(1e-5 - 1e-12 <= lr <= 1e-2 for lr in lrs)
        ratios = np.log(np.asarray(lrs) / 5e-4) / np.log(1.5)
        np.testing.assert_allclose(ratios, np.round(ratios), atol=1e-3)
        # resume: the adapted rate comes back from the checkpoint's optimiser state
        state = ckpt.load_state(tmp_path)
        saved = float(np.asarray(state["opt_state"]["hyperparams"]["learning_rate"]))
        assert saved == pytest.approx(lrs[-1], rel=1e-6)
        resumed = run_training(compose_system_config("train", TINY + [
            f"backend={backend}", f"task={task}", "algo.total_timesteps=256",
            f"ai.training.output_dir={tmp_path / 'resumed'}", f"resume={tmp_path}"]))
        assert resumed.env_steps == 256
        ratio = resumed.history[0]["learning_rate"] / saved
        assert min(abs(ratio - r) for r in (1.5 ** k for k in range(-4, 5))) < 1e-4
    else:
        assert lrs == [pytest.approx(3e-4)] * 3
    assert jax.tree.leaves(result.history)
