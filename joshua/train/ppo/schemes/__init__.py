"""The PPO schemes, each a whole update step readable top to bottom: `cleanrl` (CleanRL's
ppo_continuous_action.py) and `brax` (Brax's PPO). Each has `learn(...)`, from the collected unroll to
the new parameters; the rollout, the normaliser and the epochs of Adam steps (joshua/train/ppo/epochs.py)
are shared. The scheme also fixes the policy (PPOSettings.network)."""

from joshua.train.ppo.schemes import brax, cleanrl

LEARN = {"cleanrl": cleanrl.learn, "brax": brax.learn}

__all__ = ["LEARN", "brax", "cleanrl"]
