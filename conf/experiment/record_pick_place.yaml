# @package _global_
# record.py: the 50 scripted-expert pick_place demonstrations of docs/imitation.md,
#   python record.py experiment=record_pick_place
# The expert publishes on the command topic a person's teleop uses; the sim resets each episode (box
# and goal drawn from the task's workspace) and its verdict ends the episode and is stored with it;
# a failed demonstration is not kept.
defaults:
  - override /robot: sim_arm_pick_place

ai:
  data_store:
    teleop: expert
    reset_service: /sim/reset_episode
    episode_info_topic: /sim/episode
    episode_time_s: 0        # the sim's verdict ends each episode
    num_episodes: 50
    discard_failed: true
    base_path: outputs/datasets/pick_place_demos
    metadata:
      task: pick up the red box and place it at the green marker
