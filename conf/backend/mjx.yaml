# @package _global_
# PPO on MJX (joshua/train/ppo). The hyperparameters live under the top-level alias `backend`, so
# `backend.learning_rate=1e-4` works on the command line; train.yaml copies them into
# ai.training.ppo. CleanRL-style defaults (GAE γ 0.99 λ 0.95, clip 0.2, 4 epochs × 32 minibatches).
ai:
  training:
    backend: mjx
backend:
  num_envs: 2048
  total_timesteps: 50000000
  num_steps: 80                 # unroll per env per update (batch = num_envs × num_steps)
  learning_rate: 3.0e-4
  anneal_lr: false
  lr_schedule: constant         # or adaptive: rsl_rl's KL-adaptive rate per minibatch (joshua/train/ppo/schedule.py)
  desired_kl: 0.01              # adaptive: the rate falls ÷1.5 above 2× this KL, rises ×1.5 below ½×
  min_learning_rate: 1.0e-5     # adaptive: the rate's clamp
  max_learning_rate: 1.0e-2
  gamma: 0.99
  gae_lambda: 0.95
  update_epochs: 4
  num_minibatches: 32
  clip_coef: 0.2
  clip_vloss: false
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5            # 0 = no clipping
  norm_adv: true
  normalize_observations: true
  reward_scale: 1.0
  hidden_sizes: [256, 256]
  activation: relu
  shared_backbone: false        # true: one 256-256 trunk with actor and critic heads (the seed's figure)
  stacked_trunks: true          # actor and critic trunks as one stacked MLP (false: two modules)
  flat_params: true             # the minibatch steps carry parameters and Adam moments as one flat vector (false: the tree)
  segment_length: 0             # >0: Brax's per-minibatch GAE on segments of this many steps
  recompute_advantages: false   # true: GAE again with the current value function before every epoch
  advantage_form: gae           # or vtrace (Brax's policy advantage: r + γ·G^λ(next) − V)
  obs_clip: 10.0                # ± clip of normalised observations (CleanRL); < 0: none (Brax)
  policy_distribution: gaussian  # or tanh_normal (Brax's squashed Gaussian with a per-state std)
  target_kl: 0.0                # 0 = no early stop
  init_log_std: 0.0
  network_init: orthogonal      # CleanRL's initial weights; lecun_uniform: Brax's
  eval_envs: 0                  # >0: deterministic evaluation episodes at each log
