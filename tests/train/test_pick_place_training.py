"""A tiny pick_place run on the CPU improves its return: the task's terms, latches and PPO settings
(conf/algo_task/ppo_pick_place.yaml) train end to end; the 20M-step figures are a GPU bench."""

from __future__ import annotations

import numpy as np
import pytest

from joshua.config.compose import compose_system_config
from joshua.train.trainer import run_training

pytestmark = pytest.mark.slow


def test_tiny_pick_place_run_improves_return(tmp_path):
    updates = 8   # the return rises by ~20 % over these (the test asks 10 %)
    config = compose_system_config("train", [
        "task=pick_place", "tracking=none", f"ai.training.output_dir={tmp_path}",
        "algo.num_envs=64", "algo.num_steps=20", "algo.num_minibatches=4", "algo.update_epochs=4",
        f"algo.total_timesteps={64 * 20 * updates}", "algo.eval_envs=0",
        "ai.training.task.episode_length=20", "ai.training.log_interval=1",
    ])
    assert config.ai.training.ppo.segment_length == 10 and config.ai.training.ppo.gamma == pytest.approx(0.97)
    result = run_training(config)
    returns = [h["episode_return"] for h in result.history]
    assert len(returns) == updates
    first, last = np.mean(returns[:3]), np.mean(returns[-3:])
    assert last > first + 0.1 * abs(first), f"return did not improve: {first:.2f} → {last:.2f}"
