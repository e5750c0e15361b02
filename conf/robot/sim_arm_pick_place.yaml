# The sim arm running pick_place episodes: per episode the box and the goal are drawn from
# conf/task/pick_place.yaml's workspace (the one the MJX policy trained on) and the episode is
# judged by the same rule (box within 3 cm of the goal for the last 0.5 s). `python eval.py` and
# `record.py` reset episodes through robot.sim.reset_service.
defaults:
  - sim_arm
  - _self_
sim:
  target_topic: /target_position    # the goal
  target_period_s: 0
  episode_task: pick_place
  object_topic: /object_pose        # std_msgs/Float64MultiArray: x y z qw qx qy qz of the box
  episode_topic: /sim/episode       # std_msgs/String JSON: episode, seed, state, t, distance, success
  reset_service: /sim/reset_episode # std_srvs/Trigger
  episode_s: 0                      # 0: the task's 150 steps × 40 ms = 6 s
  seed: 0
