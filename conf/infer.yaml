# Entry config of infer.py: compose a robot and a model into a SystemConfig (proto/joshua.proto).
# Every key below `hydra` mirrors a SystemConfig field; see docs/config.md.
defaults:
  - robot: sim_arm
  - model: random_noise        # conf/model/*.yaml, package ai.model
  - _self_

operation_mode: AI_INFERENCE

# The default run (`./run.sh`, `python infer.py`) is the whole loop on a laptop: the simulated
# MuJoCo arm (joshua/ros/sim_robot.py, a subprocess) and the inference node on ROS 2, for 10 s,
# then the summary. On a real robot: `python infer.py robot=<yours> run.with_sim=false
# run.duration_s=0` and, once the logged actions look right, `ai.model.enable_control=true`.
run:
  name: infer
  duration_s: 10     # 0 = until Ctrl-C (or max_cycles)
  max_cycles: 0
  dry_run: false     # true: synthetic observations, no ROS graph
  with_sim: true     # start the simulated MuJoCo robot beside the node (false on a real robot)
  log_level: INFO

ai:
  model:
    # Commands are published only where they can move nothing real: with the simulated robot.
    # Without it this follows run.with_sim to false (compute and log only) unless set explicitly.
    enable_control: ${run.with_sim}

hydra:
  job:
    chdir: false
  run:
    dir: outputs/${run.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: outputs/${run.name}/multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
