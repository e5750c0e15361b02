# Entry config of train.py: `python train.py task=ant backend=mjx`, `task=reach
# algo.learning_rate=3e-4`, `algo=rsl_rl`, `resume=<run dir>`, `seed=1`, `viewer=live`; `-m` sweeps
# these. `algo`, `seed`, `resume` and `viewer` are command-line aliases (listed in _aliases_),
# interpolated into ai.training below and dropped before the SystemConfig is compiled.
defaults:
  - robot: sim_arm
  - task: ant          # conf/task/*.yaml, package ai.training.task
  - algo: ppo          # conf/algo/*.yaml (ppo | rsl_rl): PPO hyperparameters under `algo`
  - backend: mjx       # conf/backend/*.yaml: the trainer, mjx | lerobot (isaac: mjx + algo=rsl_rl + Isaac Lab tasks)
  - tracking: mlflow   # conf/tracking/*.yaml (mlflow | none), under `tracking`, copied to ai.tracking
  - optional task_port: ${backend}_${task}   # conf/task_port/: backend=isaac task=ant → the Isaac Lab Ant port
  - optional algo_task: ${algo}_${task}      # conf/algo_task/: an algo's settings for one task (ppo_pick_place)
  - _self_
  - experiment: null       # conf/experiment/*.yaml: `# @package _global_` overrides of a whole setup
  - hparams_search: null   # conf/hparams_search/*.yaml: Optuna sweeps (`-m hparams_search=reach_optuna`)

_aliases_: [algo, seed, resume, viewer, tracking, policy, dataset]   # policy, dataset: backend=lerobot
seed: 0
resume: ""             # a run dir (or checkpoint dir) to continue from
viewer: none           # none | video (mp4 every video_interval updates + at the end) | live

operation_mode: TRAINING

ai:
  tracking: ${tracking}
  training:
    ppo: ${oc.select:algo,null}   # backend=lerobot has no algo
    seed: ${seed}
    resume: ${resume}
    viewer: ${viewer}
    output_dir: ""         # "" = the run dir (run.output_dir, the Hydra run dir)
    # null = unset = the default declared once in joshua/config/training.py (docs/training.md)
    save_interval: null    # updates between checkpoints (and one at the end)
    log_interval: null     # updates between progress lines / metrics (the only host sync)
    video_interval: 0      # updates between videos (0 = only at the end when viewer != none)
    max_seconds: null      # wall-clock budget (s): stop with a checkpoint at the first log point past it
    video_steps: null      # video length in control steps (null: min(episode length, 300))

run:
  name: train_${oc.select:ai.training.task.name,${ai.training.backend}}   # backend=lerobot has no task
  log_level: INFO

hydra:
  callbacks:
    moved_keys:     # a sweep parameter under a renamed key fails before the first job
      _target_: joshua.config.sweep_check.MovedKeysCheck
    mlflow_sweep:   # a multirun is one MLflow parent run with a nested run per job
      _target_: joshua.tracking.hydra_callback.MlflowSweepCallback
  job:
    chdir: false
  run:
    dir: outputs/${run.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: outputs/${run.name}/multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
