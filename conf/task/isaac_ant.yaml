# @package ai.training.task
# Isaac Lab's direct Ant (Isaac-Ant-Direct-v0, isaaclab_tasks/direct/ant/ant_env.py +
# direct/locomotion/locomotion_env.py) on MJX; docs/isaac_port.md maps every line to its source.
# 60 Hz control = 2 × 1/120 s physics (AntEnvCfg: sim.dt 1/120, decimation 2), 15 s = 900 steps.
# Observation 36: height 1, local lin vel 3, local ang vel 3, yaw, roll, angle to target, up and
# heading projections, 8 scaled joint positions, 8 joint velocities × 0.2, 8 previous actions.
# Reward: progress + 0.5 alive + 0.1 upright + 0.5 heading − 0.005 Σa² − 0.05 Σ|a·q̇·0.2| −
# joints at limit; −2 (the whole reward) on the step the torso falls below 0.31 m, which ends the
# episode. Starts at the default state (Isaac adds no noise), so every episode starts alike.
# `backend=isaac task=ant` selects this file (conf/task_port/isaac_ant.yaml).
name: isaac_ant
mjcf: brax:envs/assets/ant.xml
control_dt: 0.016666666666666666
physics_substeps: 2
episode_length: 900
auto_reset: cached               # no reset randomisation: a fresh start equals the cached one
# RK4: semi-implicit Euler diverges at 1/120 s for nv_ant's light legs under 30 N·m (isaac_ant.py)
solver: {solver: newton, iterations: 1, ls_iterations: 4, eulerdamp: false, integrator: rk4,
        fused_solve: false}   # the ant.yaml key, kept off here: untimed on this task
params: {joint_gear: 15.0, action_scale: 0.5, effort_limit: 30.0, start_height: 0.5, target: [1000.0, 0.0, 0.0],
         observation_size: 36, action_size: 8}   # AntEnvCfg observation_space, action_space
observations:
  - {name: root_height}
  - {name: root_linear_velocity_local}
  - {name: root_angular_velocity_local, params: {scale: 1.0}}   # angular_velocity_scale
  - {name: root_yaw}
  - {name: root_roll}
  - {name: angle_to_target, params: {target_axis: 2}}           # Isaac's compute_rot uses z; 1 = planar
  - {name: up_projection}
  - {name: heading_projection}
  - {name: joint_positions_scaled}
  - {name: joint_velocities, params: {scale: 0.2}}              # dof_vel_scale
  - {name: last_action}
rewards:
  - {name: progress_to_target, weight: 1.0}                     # potentials − prev_potentials (÷ sim dt)
  - {name: alive_bonus, weight: 0.5}                            # alive_reward_scale
  - {name: upright_bonus, weight: 0.1, params: {threshold: 0.93}}   # up_weight
  - {name: heading_reward, weight: 0.5, params: {threshold: 0.8}}   # heading_weight
  - {name: energy_penalty, weight: 0.005, params: {kind: action}}   # actions_cost_scale
  - {name: power_penalty, weight: 0.05, params: {velocity_scale: 0.2}}  # energy_cost_scale, dof_vel_scale
  - {name: joints_at_limit, weight: 1.0, params: {threshold: 0.98}}
  - {name: death_cost, weight: -2.0}                            # replaces the step's reward
terminations:
  - {name: fallen, params: {min_z: 0.31, max_z: 1000.0}}        # termination_height
  - {name: max_steps}
resets: []
# IsaacGymEnvs' Ant instead randomises the start: joints U(±0.2) rad, velocities U(±0.1) — with
# auto_reset: fresh, e.g. resets: [{name: randomize_init, params: {noise: 0.2, velocity_noise: 0.1, joints: robot}}]
# (randomize_init draws normal velocities).
