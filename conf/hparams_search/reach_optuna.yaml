# @package _global_
# Optuna (TPE) search over PPO settings on reach, maximising each job's objective (final return).
#   python train.py -m hparams_search=reach_optuna [hydra.sweeper.n_trials=20]
defaults:
  - override /task: reach
  - override /hydra/sweeper: optuna

hydra:
  sweeper:
    direction: maximize
    study_name: reach_ppo
    storage: null          # in memory; e.g. sqlite:///outputs/optuna.db to resume a study
    n_trials: 8
    n_jobs: 1
    sampler:
      seed: 0
    params:
      algo.learning_rate: tag(log, interval(1e-4, 3e-3))
      algo.ent_coef: interval(0.0, 0.01)
      algo.gae_lambda: choice(0.9, 0.95, 0.98)
