# Entry config of eval.py: N closed-loop episodes of a model against the simulated robot, through
# the ROS 2 inference node (joshua/evaluate.py, docs/evaluation.md):
#   python eval.py model=ppo_pick_place ai.model.checkpoint=<run dir> ai.evaluation.episodes=100
#   python eval.py model=random_noise ai.evaluation.episodes=2
defaults:
  - robot: sim_arm_pick_place  # the sim robot running pick_place episodes (reset service, verdicts)
  - model: random_noise        # conf/model/*.yaml, package ai.model
  - tracking: mlflow           # one MLflow run per evaluation (experiment "eval_<task>")
  - _self_

_aliases_: [tracking]
operation_mode: EVALUATION

ai:
  tracking: ${tracking}
  model:
    enable_control: true       # the sim robot only: evaluation always runs with it
  evaluation:
    episodes: 10
    seed: 0
    videos: 3                  # the first 3 episodes on the front camera, one mp4 in the run dir
    ready_timeout_s: 120       # model load (SmolVLA on a CPU takes ~30 s)

tracking:
  experiment: eval_${oc.select:robot.sim.episode_task,sim}

run:
  name: eval
  duration_s: 0
  with_sim: true
  log_level: INFO

hydra:
  job:
    chdir: false
  run:
    dir: outputs/${run.name}/${now:%Y-%m-%d_%H-%M-%S}
