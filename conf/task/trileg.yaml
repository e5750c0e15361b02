# @package ai.training.task
# Trileg (joshua/envs/assets/trileg.xml): three legs at 120°, hip yaw + hip pitch + knee each,
# with the Isaac ant's locomotion terms, torques (7.5 N·m per unit action, 30 N·m limit), timing
# and termination height (conf/task/isaac_ant.yaml; docs/isaac_port.md). Observation 1+3+3+5 +
# 3×9 = 39. Walk target 1000 m along +x, between the two front legs.
name: trileg
mjcf: joshua/envs/assets/trileg.xml
control_dt: 0.016666666666666666
physics_substeps: 2
episode_length: 900
auto_reset: cached
# RK4 as the Isaac ant: under Euler, trained policies drove up to 6 % of episodes to blow-ups (trileg.py)
solver: {solver: newton, iterations: 1, ls_iterations: 4, eulerdamp: false, integrator: rk4}
params: {joint_gear: 15.0, action_scale: 0.5, effort_limit: 30.0, start_height: 0.5, target: [1000.0, 0.0, 0.0],
         observation_size: 39, action_size: 9}
observations:
  - {name: root_height}
  - {name: root_linear_velocity_local}
  - {name: root_angular_velocity_local, params: {scale: 1.0}}
  - {name: root_yaw}
  - {name: root_roll}
  - {name: angle_to_target, params: {target_axis: 2}}
  - {name: up_projection}
  - {name: heading_projection}
  - {name: joint_positions_scaled}
  - {name: joint_velocities, params: {scale: 0.2}}
  - {name: last_action}
rewards:
  - {name: progress_to_target, weight: 1.0}
  - {name: alive_bonus, weight: 0.5}
  - {name: upright_bonus, weight: 0.1, params: {threshold: 0.93}}
  - {name: heading_reward, weight: 0.5, params: {threshold: 0.8}}
  - {name: energy_penalty, weight: 0.005, params: {kind: action}}
  - {name: power_penalty, weight: 0.05, params: {velocity_scale: 0.2}}
  - {name: joints_at_limit, weight: 1.0, params: {threshold: 0.98}}
  - {name: death_cost, weight: -2.0}
terminations:
  - {name: fallen, params: {min_z: 0.31, max_z: 1000.0}}
  - {name: max_steps}
resets: []
