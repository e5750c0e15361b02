# @package _global_
# Imitation learning with LeRobot on a LeRobot v3 dataset (joshua/train/lerobot_finetune.py,
# docs/lerobot_finetune.md):
#   python train.py backend=lerobot policy=smolvla dataset.root=<dataset folder> [policy.path=<checkpoint>]
#   python train.py backend=lerobot policy=act dataset.root=<dir> dataset.val_episodes=[0] ai.training.lerobot.steps=5000
# `policy` (conf/policy/*.yaml) and `dataset` are command-line aliases copied into ai.training.lerobot.
# No `algo`: a fine-tune has no PPO hyperparameters (ai.training.ppo stays unset). There is no task
# either (the data is the task).
defaults:
  - /policy: smolvla
  - override /algo: null

ai:
  training:
    backend: lerobot
    task: null
    lerobot:               # null = the default declared in joshua/config/training.py (docs/training.md)
      policy: ${policy}
      dataset: ${dataset}
      steps: null             # optimizer steps in the whole run
      batch_size: null
      num_workers: 4          # DataLoader workers (0 = decode in the training process)
      log_interval: null      # steps between metrics (the host reads the device only here)
      save_interval: null     # steps between checkpoints (and one at the end)
      eval_interval: null     # steps between validation passes on dataset.val_episodes (and one at the end)
      eval_batches: 0         # validation batches per pass (0 = all)
      learning_rate: 0        # 0 = the policy's optimizer preset (SmolVLA 1e-4, ACT 1e-5, diffusion 1e-4)
      device: auto            # cuda where visible, else cpu
      amp: false              # bfloat16 autocast on CUDA
      rename_map: {}          # dataset key → checkpoint key, e.g. {observation.images.front: observation.images.camera1}

dataset:
  root: ""              # the dataset folder (holds meta/info.json), e.g. what record.py wrote
  repo_id: ""           # "" = local/<folder name>
  episodes: []          # training episodes ([] = every episode not in val_episodes)
  val_episodes: []      # held out: val/loss and val/action_mse every eval_interval steps
  video_backend: ""     # pyav | torchcodec ("" = the one that loads here)
