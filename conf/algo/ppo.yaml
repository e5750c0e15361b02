# @package _global_
# PPO hyperparameters (joshua/train/ppo) under the top-level alias `algo`, so `algo.learning_rate=1e-4`
# works on the command line; train.yaml copies them into ai.training.ppo. Every key is null here:
# null = unset = the default declared once in joshua/config/training.py (PPOValues; docs/training.md
# lists the defaults and ranges), CleanRL's scheme and settings (GAE γ 0.99 λ 0.95, clip 0.2, 4 epochs
# × 32 minibatches). The keys are listed so that each one can be overridden without a `+`; the written
# system_config.pbtxt holds every value used.
algo:
  scheme: null                  # cleanrl, or brax: Brax's PPO (segments, vtrace, tanh-normal policy, lecun_uniform)
  num_envs: null
  total_timesteps: null
  num_steps: null               # unroll per env per update (batch = num_envs × num_steps)
  learning_rate: null
  anneal_lr: null
  lr_schedule: null             # or adaptive: rsl_rl's KL-adaptive rate per minibatch (joshua/train/ppo/schedule.py)
  desired_kl: null              # adaptive: the rate falls ÷1.5 above 2× this KL, rises ×1.5 below ½×
  min_learning_rate: null       # adaptive: the rate's clamp
  max_learning_rate: null
  gamma: null
  gae_lambda: null
  update_epochs: null
  num_minibatches: null
  clip_coef: null
  clip_vloss: null
  ent_coef: null
  vf_coef: null
  max_grad_norm: null           # 0 = no clipping
  adam_eps: null
  norm_adv: null
  norm_adv_batch: null          # scheme cleanrl, true: advantages normalised over the whole batch (rsl_rl)
  normalize_observations: null
  reward_scale: null
  hidden_sizes: null
  activation: null
  shared_backbone: null         # true: one trunk with actor and critic heads
  segment_length: null          # scheme brax: steps per segment (GAE recomputed per minibatch on each)
  obs_clip: null                # ± clip of normalised observations; <= 0: none (Brax)
  target_kl: null               # 0 = no early stop
  init_log_std: null
  eval_envs: null               # > 0: deterministic evaluation episodes at each log
