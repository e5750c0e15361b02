# @package ai.model
# A pick_place PPO policy on the sim arm: PPO_POLICY observing the box pose and the goal that the
# sim robot publishes in episodes (robot=sim_arm_pick_place).
#   python infer.py model=ppo_pick_place robot=sim_arm_pick_place ai.model.checkpoint=<run>
defaults:
  - ppo_policy
  - _self_
input_topics:
  - {name: /joint_states, msg_type: sensor_msgs/JointState, required: true}
  - {name: /target_position, msg_type: geometry_msgs/PointStamped, required: true, key: target_position}
  - {name: /object_pose, msg_type: std_msgs/Float64MultiArray, required: true, key: object_pose}
