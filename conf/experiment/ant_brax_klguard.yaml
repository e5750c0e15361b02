# @package _global_
# Brax's PPO on the ant (experiment=ant_brax) with a KL guard: `python train.py experiment=ant_brax_klguard`.
# The rate stays at Brax's constant 3e-4 while a minibatch's KL to the rollout policy is under 0.1
# (2 × desired_kl), and falls ÷1.5 per minibatch above it (rsl_rl's adaptive rule, floor 3e-5; it
# climbs back ×1.5 when KL < 0.025, never above 3e-4). Healthy runs sit near KL 0.03–0.05, so the guard
# only acts on a spike: without it, 1 of 8 replica seeds collapsed late (5,982 at 45.7M → 345 at 50M,
# KL 0.073 and clip fraction 0.30 at its last log). On an H100, at 50M steps: 8 seeds 5,504, 4,912,
# 5,332, 5,357, 5,181, 3,889, 4,878, 4,880 and one run 5,697 (mean 5,070, median 5,181), against
# Brax's 5,167, 4,922, 5,110, 4,970, 5,510, 5,027 (mean 5,118, median 5,069), at 1.47× Brax's
# env-steps/s (docs/bench_ppo.md, session 14). The bench's ours (bench/ppo_throughput.py --ours-extra).
defaults:
  - ant_brax
  - _self_

backend:
  lr_schedule: adaptive
  desired_kl: 0.05
  min_learning_rate: 3.0e-5
  max_learning_rate: 3.0e-4
