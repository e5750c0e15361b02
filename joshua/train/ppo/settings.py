"""PPOSettings: a PPOConfig with its defaults applied, as plain Python (static under jit), and what
its scheme implies (the policy's distribution and initial weights)."""

from __future__ import annotations

from dataclasses import dataclass

from joshua.config.training import SCHEME_POLICY, PPOValues
from joshua.train.ppo.networks import ActorCritic


@dataclass(frozen=True)
class PPOSettings(PPOValues):
    """The fields, their defaults and their allowed values are PPOValues' (joshua/config/training.py),
    declared there once."""

    @property
    def adaptive_lr(self) -> bool:
        return self.lr_schedule == "adaptive"

    @property
    def policy_distribution(self) -> str:
        return SCHEME_POLICY[self.scheme][0]

    @property
    def network_init(self) -> str:
        return SCHEME_POLICY[self.scheme][1]

    @property
    def squash(self) -> bool:
        return self.policy_distribution == "tanh_normal"

    @property
    def batch_size(self) -> int:
        return self.num_envs * self.num_steps

    @property
    def num_updates(self) -> int:
        return max(1, -(-self.total_timesteps // self.batch_size))

    def network(self, action_size: int) -> ActorCritic:
        return ActorCritic(action_size, tuple(self.hidden_sizes), self.activation, self.shared_backbone,
                           self.init_log_std, self.policy_distribution, self.network_init)
