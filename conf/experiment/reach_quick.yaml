# @package _global_
# A short reach run for a CPU: `python train.py experiment=reach_quick` (2-4 minutes on 2 cores, the
# first ~50 s compiling; a second launch loads the compiled update from outputs/jax_cache). The
# objective is the mean return of the newest ended episodes (no evaluation, to keep it short).
defaults:
  - override /task: reach

algo:
  num_envs: 64
  num_steps: 16
  total_timesteps: 100000
  num_minibatches: 4
ai:
  training:
    log_interval: 5
