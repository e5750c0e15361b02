# @package ai.training.task
# The sim arm's end effector to a random target in front of it. Actions are joint position
# targets around the home pose (±action_scale rad; the gripper over its range). Success: the end
# effector within success_threshold (m) of the target at the episode's end.
name: reach
mjcf: joshua/envs/assets/sim_arm.xml
control_dt: 0.04
physics_substeps: 10
episode_length: 100
auto_reset: fresh
params: {action_scale: 1.5, success_threshold: 0.05}
solver: {iterations: 2, ls_iterations: 4, eulerdamp: false, contact_pairs: [object_table]}  # the box only rests
observations:
  - {name: joint_positions}
  - {name: joint_velocities, params: {scale: 0.1}}
  - {name: target_position}
  - {name: relative_position, params: {a: end_effector, b: target}}
rewards:
  - {name: distance_reward, weight: 1.0, params: {a: end_effector, b: target, kind: tanh, scale: 0.1}}
  - {name: distance_reward, weight: 1.0, params: {a: end_effector, b: target, kind: linear}}
  - {name: success_bonus, weight: 1.0, params: {a: end_effector, b: target, threshold: 0.05}}
  - {name: energy_penalty, weight: 0.001, params: {kind: velocity}}
terminations:
  - {name: max_steps}
resets:
  - {name: randomize_init, params: {noise: 0.05, velocity_noise: 0.0, joints: robot}}
  - {name: randomize_target, params: {low: [0.25, -0.3, 0.05], high: [0.55, 0.3, 0.35]}}
