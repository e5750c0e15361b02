# @package ai.training.task
# The sim arm picks the box off the table and places it at the goal: on the table (30 % of
# episodes) or in the air. Success (joshua/envs/tasks/pick_place.py): at the episode's end the box
# has been within 3 cm of the goal for the last 0.5 s — placed, not passed through.
# Actions: each arm joint steps from where it is (±action_scale rad per 40 ms step); the gripper's
# action is absolute (−1 closed, +1 open). Rewards follow MuJoCo Playground's PandaPickCube in
# shape (written here): reach the box; once the gripper has reached it (the `reached` latch),
# bring the box to the goal; a bonus while it is there; fingers on the table cost.
# PPO settings for this task (algo=ppo): conf/algo_task/ppo_pick_place.yaml.
name: pick_place
mjcf: joshua/envs/assets/sim_arm.xml
control_dt: 0.04
physics_substeps: 10
episode_length: 150
auto_reset: fresh
params: {relative_actions: true, action_scale: 0.1, success_threshold: 0.03, hold_s: 0.5, reach_threshold: 0.02}
solver: {iterations: 4, ls_iterations: 8, eulerdamp: false, unroll_substeps: false}  # rolled: minutes less compile on a GPU
observations:
  - {name: joint_positions}
  - {name: joint_velocities, params: {scale: 0.1}}
  - {name: object_pose}
  - {name: target_position}
  - {name: relative_position, params: {a: end_effector, b: object}}
  - {name: relative_position, params: {a: object, b: target}}
rewards:
  - {name: distance_reward, weight: 4.0, params: {a: end_effector, b: object, kind: tanh, scale: 0.2}}
  - {name: distance_reward, weight: 8.0, params: {a: object, b: target, kind: tanh, scale: 0.2, gate: reached}}
  - {name: success_bonus, weight: 4.0, params: {a: object, b: target, threshold: 0.03, gate: reached}}
  - {name: lift_reward, weight: 0.5, params: {point: object, height: 0.03, rest_z: 0.025}}
  - {name: contact_penalty, weight: 1.0, params: {pairs: [left_table, right_table]}}
  - {name: energy_penalty, weight: 0.001, params: {kind: velocity}}
terminations:
  - {name: out_of_bounds, params: {point: object, low: [-0.3, -0.6, -0.05], high: [0.9, 0.6, 1.0]}}
  - {name: max_steps}
# The workspace: the box on the table in front of the arm (yaw ±0.4 rad), the goal above the
# table or on it. The sim robot draws its episodes from these same terms (robot.sim.episode_task).
resets:
  - {name: randomize_init, params: {noise: 0.05, velocity_noise: 0.0, joints: robot}}
  - {name: randomize_object, params: {low: [0.35, -0.15], high: [0.55, 0.15], yaw: 0.4}}
  - {name: randomize_target, params: {low: [0.3, -0.2, 0.08], high: [0.55, 0.2, 0.3], table_fraction: 0.3, table_z: 0.025}}
