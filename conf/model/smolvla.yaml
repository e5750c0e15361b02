# @package ai.model
# SmolVLA (LeRobot's vision-language-action policy): cameras + joint state + task text → action chunks.
# Run: python infer.py model=smolvla ai.model.checkpoint=<pretrained_model dir>   (docs/smolvla.md)
# The checkpoint is a local folder (lerobot-train's .../checkpoints/last/pretrained_model, or one from
# `python -m joshua.tools.tiny_smolvla DIR`) or a hub id already in the local HF cache: nothing downloads.
_target_: joshua.models.smolvla.SmolVLAModel
type: SMOL_VLA
checkpoint: lerobot/smolvla_base
device: auto              # cuda:0 where torch sees a GPU, else cpu
action_dim: ${len:${robot.joints}}
seed: 0                   # seeds the flow-matching noise
trigger: TIMER
control_rate_hz: 30.0     # the node publishes one queued action per cycle, refilling from each chunk
max_input_age_ms: 500.0
max_chunk_age_ms: 2000.0   # one 50-action chunk at 30 Hz (1.7 s) runs open loop, as SmolVLA is trained to; lower re-plans sooner
enable_control: false     # careful default: compute and log; set true to move the robot
input_topics:
  - {name: /joint_states, msg_type: sensor_msgs/JointState, required: true}
  - {name: /camera/front/image_raw, msg_type: sensor_msgs/Image, required: true, camera: front}
  - {name: /camera/wrist/image_raw, msg_type: sensor_msgs/Image, required: true, camera: wrist}
  - {name: /task_description, msg_type: std_msgs/String, required: false}
output_topic: /action_commands
output_msg_type: std_msgs/Float64MultiArray
smolvla:
  camera_map: {front: camera1, wrist: camera2}   # robot camera → policy image key (observation.images.*)
  num_steps: 0            # flow-matching steps; 0 = the checkpoint's (SmolVLA: 10)
  dtype: auto             # bfloat16 on a GPU, float32 on the CPU; float32/tf32/bfloat16 to force
  sampler: fast           # fast (static KV cache + CUDA graph) or stock (LeRobot's predict_action_chunk)
  eager: false            # true: no CUDA-graph capture
  compile: false          # torch.compile the sampler before capture (slow first call)
  robot_type: ""
