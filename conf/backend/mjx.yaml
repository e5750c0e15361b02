# @package _global_
# The MJX trainer: PPO on MJX (joshua/train/ppo) with the hyperparameters of the `algo` group
# (conf/algo/: ppo, the default, or rsl_rl), overridden as `algo.learning_rate=1e-4`.
ai:
  training:
    backend: mjx
