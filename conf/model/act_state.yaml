# @package ai.model
# ACT trained on a dataset with observation.environment_state and no cameras
# (`record.py experiment=record_pick_place_state`): the node feeds it the sim robot's box pose and
# goal, concatenated in the recording's order.
#   python eval.py model=act_state ai.model.checkpoint=<run dir>
defaults:
  - act
  - _self_
input_topics:
  - {name: /joint_states, msg_type: sensor_msgs/JointState, required: true}
  - {name: /object_pose, msg_type: std_msgs/Float64MultiArray, required: true, key: object_pose}
  - {name: /target_position, msg_type: geometry_msgs/PointStamped, required: true, key: target_position}
custom_params:
  environment_state: [object_pose, target_position]   # = ai.data_store.environment_state's topics, in order
