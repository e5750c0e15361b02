# @package _global_
# rsl_rl's PPO: the settings Isaac Lab ships for its Ant (isaaclab_tasks/direct/ant/agents/
# rsl_rl_ppo_cfg.py, AntPPORunnerCfg), on the MJX trainer like algo=ppo. `backend=isaac` is this
# algo plus the Isaac Lab task ports (conf/backend/isaac.yaml). Every value can be overridden
# (`algo.desired_kl=0.02`).
algo:
  scheme: cleanrl               # rsl_rl's update: GAE once per update, single steps shuffled, a Gaussian policy
  num_envs: 4096                # AntEnvCfg.scene.num_envs
  total_timesteps: 131072000    # max_iterations 1000 × 32 steps × 4096 envs
  num_steps: 32                 # num_steps_per_env
  learning_rate: 5.0e-4         # learning_rate (the adaptive schedule's start)
  lr_schedule: adaptive         # schedule "adaptive": KL-adaptive per minibatch
  desired_kl: 0.01
  min_learning_rate: 1.0e-5     # rsl_rl PPO.update's clamp
  max_learning_rate: 1.0e-2
  anneal_lr: false
  gamma: 0.99
  gae_lambda: 0.95              # lam
  update_epochs: 5              # num_learning_epochs
  num_minibatches: 4            # num_mini_batches
  clip_coef: 0.2                # clip_param
  clip_vloss: true              # use_clipped_value_loss
  ent_coef: 0.0                 # entropy_coef
  vf_coef: 2.0                  # value_loss_coef 1.0 on rsl_rl's un-halved MSE = 2.0 × our 0.5·MSE
  max_grad_norm: 1.0
  norm_adv: true
  norm_adv_batch: true          # rsl_rl normalises advantages over the whole batch
  normalize_observations: false # obs_normalization False (empirical_normalization in older configs)
  reward_scale: 1.0
  hidden_sizes: [400, 200, 100] # actor and critic hidden_dims
  activation: elu
  shared_backbone: false
  target_kl: 0.0                # no early stop (rsl_rl has none)
  init_log_std: 0.0             # init_noise_std 1.0
  adam_eps: 1.0e-8              # torch.optim.Adam's default
  eval_envs: 0
