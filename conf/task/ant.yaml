# @package ai.training.task
# Ant forward locomotion on Brax's ant.xml (from the installed brax package) with Brax's MJX
# settings (brax/envs/ant.py, backend="mjx"): dt 0.05 = 5 × 0.01 s, Newton 1 iteration / 4 line
# search, no Euler damping; reward = forward velocity + 1 alive − 0.5 Σa²; done when the torso z
# leaves [0.2, 1.0]; start = init_qpos + U(±0.1), qvel = 0.1·N(0,1); restart from the first start
# state like Brax's AutoResetWrapper. Observation = Brax's 27: qpos[2:] then qvel.
name: ant
mjcf: brax:envs/assets/ant.xml
control_dt: 0.05
physics_substeps: 5
episode_length: 1000
auto_reset: cached
# fused_solve: MJX's small SPD solves as one kernel each, on GPU only (same physics in fewer kernel
# launches: ~19 % faster stepping, docs/bench_ppo.md)
solver: {solver: newton, iterations: 1, ls_iterations: 4, eulerdamp: false, fused_solve: auto}
observations:
  - {name: body_pose}            # torso z + quaternion
  - {name: joint_positions}      # 8 hinge angles
  - {name: root_velocity}        # torso linear + angular velocity
  - {name: joint_velocities}     # 8 hinge velocities
  # - {name: contact_forces}     # Gym's cfrc_ext (off in Brax's ant: use_contact_forces=False)
rewards:
  - {name: forward_velocity, weight: 1.0}
  - {name: alive_bonus, weight: 1.0}
  - {name: energy_penalty, weight: 0.5}
terminations:
  - {name: fallen, params: {min_z: 0.2, max_z: 1.0}}
  - {name: max_steps}
resets:
  - {name: randomize_init, params: {noise: 0.1, velocity_noise: 0.1}}
