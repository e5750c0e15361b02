# @package _global_
# A short reach run for a laptop CPU: `python train.py experiment=reach_quick` (about a minute).
defaults:
  - override /task: reach

backend:
  num_envs: 64
  num_steps: 16
  total_timesteps: 100000
  num_minibatches: 4
ai:
  training:
    log_interval: 5
