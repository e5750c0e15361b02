# @package ai.model
# LeRobot ACT (action chunking transformer), e.g. the output of `train.py backend=lerobot policy=act`:
#   python infer.py model=act ai.model.checkpoint=<run dir or pretrained_model dir>
# Robot cameras map to the policy's image keys by name (front → observation.images.front);
# +ai.model.custom_params.camera_map={robot_cam: policy_key} maps others. Nothing downloads.
_target_: joshua.models.act.ACTModel
type: ACT
checkpoint: ""
device: auto              # cuda:0 where torch sees a GPU, else cpu
action_dim: ${len:${robot.joints}}
seed: 0
trigger: TIMER
control_rate_hz: 30.0     # the node publishes one queued action per cycle, refilling from each chunk
max_input_age_ms: 500.0
max_chunk_age_ms: 3500.0   # one 100-action ACT chunk at 30 Hz (3.3 s) runs open loop, as ACT is trained to; lower re-plans sooner
enable_control: false     # careful default: compute and log; set true to move the robot
input_topics:
  - {name: /joint_states, msg_type: sensor_msgs/JointState, required: true}
  - {name: /camera/front/image_raw, msg_type: sensor_msgs/Image, required: true, camera: front}
  - {name: /camera/wrist/image_raw, msg_type: sensor_msgs/Image, required: true, camera: wrist}
output_topic: /action_commands
output_msg_type: std_msgs/Float64MultiArray
