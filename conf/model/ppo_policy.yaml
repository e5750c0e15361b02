# @package ai.model
# PPO_POLICY: a policy trained by train.py (MJX PPO), run as a JOSHUA model (training's network,
# jitted with JAX on `device`).
#   python infer.py model=ppo_policy ai.model.checkpoint=outputs/train_reach/<run> robot.sim.target_period_s=4
# The reach policy observes the goal: the sim robot publishes its marker on /target_position
# (robot.sim.target_topic), and this input fills Observation.extras["target_position"].
_target_: joshua.models.ppo_policy.PPOPolicyModel
type: PPO_POLICY
checkpoint: ???                 # a train.py run dir or one of its checkpoints/ folders
device: cpu
action_dim: ${len:${robot.joints}}
seed: 0
trigger: TIMER
trigger_topic: /joint_states
control_rate_hz: 25.0           # 1 / the task's control_dt (reach: 0.04 s), the rate it was trained at
max_input_age_ms: 500.0
enable_control: false           # careful default; conf/infer.yaml turns it on with the sim robot
input_topics:
  - {name: /joint_states, msg_type: sensor_msgs/JointState, required: true}
  - {name: /target_position, msg_type: geometry_msgs/PointStamped, required: true, key: target_position}
output_topic: /action_commands
output_msg_type: std_msgs/Float64MultiArray
ppo_policy:
  deterministic: true
