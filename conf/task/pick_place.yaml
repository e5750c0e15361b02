# @package ai.training.task
# The sim arm picks the box off the table and places it at the goal (staged dense reward: reach
# the box, lift it, bring it to the goal). Success: the box within success_threshold of the goal.
name: pick_place
mjcf: joshua/envs/assets/sim_arm.xml
control_dt: 0.04
physics_substeps: 10
episode_length: 150
auto_reset: fresh
params: {action_scale: 1.5, success_threshold: 0.05}
solver: {iterations: 4, ls_iterations: 8, eulerdamp: false}
observations:
  - {name: joint_positions}
  - {name: joint_velocities, params: {scale: 0.1}}
  - {name: object_pose}
  - {name: target_position}
  - {name: relative_position, params: {a: end_effector, b: object}}
  - {name: relative_position, params: {a: object, b: target}}
rewards:
  - {name: distance_reward, weight: 1.0, params: {a: end_effector, b: object, kind: tanh, scale: 0.1}}
  - {name: lift_reward, weight: 2.0, params: {point: object, height: 0.1, rest_z: 0.025}}
  - {name: distance_reward, weight: 3.0, params: {a: object, b: target, kind: tanh, scale: 0.1}}
  - {name: success_bonus, weight: 5.0, params: {a: object, b: target, threshold: 0.05}}
  - {name: energy_penalty, weight: 0.001, params: {kind: velocity}}
terminations:
  - {name: out_of_bounds, params: {point: object, low: [-0.3, -0.6, -0.05], high: [0.9, 0.6, 1.0]}}
  - {name: max_steps}
resets:
  - {name: randomize_init, params: {noise: 0.05, velocity_noise: 0.0, joints: robot}}
  - {name: randomize_object, params: {low: [0.35, -0.15], high: [0.55, 0.15]}}
  - {name: randomize_target, params: {low: [0.3, -0.25, 0.1], high: [0.55, 0.25, 0.3]}}
