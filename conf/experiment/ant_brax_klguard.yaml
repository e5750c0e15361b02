# @package _global_
# Brax's PPO on the ant (experiment=ant_brax) with a KL guard: `python train.py experiment=ant_brax_klguard`.
# The rate stays at Brax's constant 3e-4 while a minibatch's KL to the rollout policy is under 0.1
# (2 × desired_kl), and falls ÷1.5 per minibatch above it (rsl_rl's adaptive rule, floor 3e-5; it
# climbs back ×1.5 when KL < 0.025, never above 3e-4). Healthy runs sit near KL 0.03–0.05, so the guard
# only acts on a spike, the kind that collapses an unguarded run late in training. It returns as Brax
# does at 50M steps and is the PPO bench's ours (bench/ppo_throughput.py --ours-extra; docs/bench_ppo.md).
defaults:
  - ant_brax
  - _self_

algo:
  lr_schedule: adaptive
  desired_kl: 0.05
  min_learning_rate: 3.0e-5
  max_learning_rate: 3.0e-4
