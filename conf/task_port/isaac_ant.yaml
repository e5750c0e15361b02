# @package ai.training.task
# `backend=isaac task=ant` → the Isaac Lab Ant port. train.yaml's defaults pick
# `task_port: ${backend}_${task}` (optional: most pairs have none) after `task`, and this file
# merges conf/task/isaac_ant.yaml over the Brax ant. Lists replace; the two dicts (solver,
# params) must name every key the Brax ant sets, so nothing of it is left (a test compares the
# result with `task=isaac_ant`).
defaults:
  - /task@_here_: isaac_ant
