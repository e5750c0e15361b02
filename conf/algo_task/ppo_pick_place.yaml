# @package _global_
# algo=ppo's settings for `task=pick_place` (picked by train.yaml's `algo_task: ${algo}_${task}`):
# Brax's PPO scheme (10-step segments, vtrace advantage, tanh-normal policy) with MuJoCo
# Playground's published PandaPickCube hyperparameters: γ 0.97, unroll 10, 8 updates per batch,
# lr 1e-3, entropy 2e-2, gradient clip 1, 2048 envs × 512 × 32 minibatches, 20M steps. Command-line
# `algo.*` overrides still win.
algo:
  num_envs: 2048
  num_steps: 80
  total_timesteps: 20000000
  learning_rate: 1.0e-3
  gamma: 0.97
  gae_lambda: 0.95
  clip_coef: 0.3
  ent_coef: 0.02
  reward_scale: 1.0
  update_epochs: 8
  num_minibatches: 32
  max_grad_norm: 1.0
  scheme: brax
  segment_length: 10
  eval_envs: 256
