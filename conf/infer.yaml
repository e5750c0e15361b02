# Entry config of infer.py: compose a robot and a model into a SystemConfig (proto/joshua.proto).
# Every key below `hydra` mirrors a SystemConfig field; see docs/config.md.
defaults:
  - robot: sim_arm
  - model@ai.model: random_noise
  - _self_

operation_mode: AI_INFERENCE

run:
  name: infer
  duration_s: 0      # 0 = until Ctrl-C (or max_cycles)
  max_cycles: 0
  dry_run: false     # true: synthetic observations, no ROS graph
  with_sim: false    # true: start the simulated MuJoCo robot beside the node
  log_level: INFO

hydra:
  job:
    chdir: false
  run:
    dir: outputs/${run.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: outputs/${run.name}/multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
