# @package ai.model
# RandomNoise: uniform actions in [noise_lower_bound, noise_upper_bound]; validates the pipeline.
_target_: joshua.models.random_noise.RandomNoiseModel
type: RANDOM_NOISE
checkpoint: ""
device: cpu
action_dim: ${len:${robot.joints}}
seed: 0
trigger: TIMER                  # TIMER: a cycle every 1/control_rate_hz; ON_MESSAGE: one per trigger_topic message
trigger_topic: /joint_states    # used by ON_MESSAGE (`ai.model.trigger=ON_MESSAGE` is enough)
control_rate_hz: 30.0
max_input_age_ms: 500.0
enable_control: false   # careful default: compute and log; set true to move the robot
input_topics:
  - {name: /joint_states, msg_type: sensor_msgs/JointState, required: true}
  - {name: /task_description, msg_type: std_msgs/String, required: false}
output_topic: /action_commands
output_msg_type: std_msgs/Float64MultiArray
random_noise:
  noise_lower_bound: -1.0
  noise_upper_bound: 1.0
