# @package _global_
# Brax's PPO on the ant, in our trainer: `python train.py experiment=ant_brax`.
# Brax's published ant hyperparameters (discount 0.97, clip 0.3, entropy 1e-2, reward scaling 10,
# 4 epochs × 32 minibatches, lr 3e-4, no gradient clipping, swish) and its PPO scheme: 5-step
# segments with advantages recomputed in every minibatch, Brax's policy advantage (vtrace), the
# tanh-normal policy, lecun_uniform weights and Adam ε 1e-8. tests/train/test_ppo_brax_loss.py
# shows this loss and gradient equal Brax's own. 2048 envs × 80 steps per update = Brax's batch
# 1024 × 32 minibatches × unroll 5. At a constant rate a late KL spike can collapse a run, so train
# with experiment=ant_brax_klguard, which adds a guard on the rate (figures: docs/bench_ppo.md).
defaults:
  - override /task: ant

algo:
  num_envs: 2048
  num_steps: 80
  total_timesteps: 50000000
  learning_rate: 3.0e-4
  gamma: 0.97
  gae_lambda: 0.95
  clip_coef: 0.3
  ent_coef: 0.01
  reward_scale: 10.0
  update_epochs: 4
  num_minibatches: 32
  activation: swish
  max_grad_norm: 0
  scheme: brax
  segment_length: 5
  adam_eps: 1.0e-8
  eval_envs: 128
