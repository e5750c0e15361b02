# @package _global_
# An alias of Isaac Lab's setup on MJX: `backend=isaac` = `backend=mjx algo=rsl_rl` plus the Isaac Lab
# port of the task where one exists (`task=ant` → task isaac_ant, conf/task_port/isaac_ant.yaml).
# It runs the MJX trainer, so the run records ai.training.backend "mjx"; the rsl_rl values are in
# ai.training.ppo. `algo=ppo` on the command line still wins over the alias's algo.
defaults:
  - override /algo: rsl_rl

ai:
  training:
    backend: mjx
