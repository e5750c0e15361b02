"""Arm control on the MuJoCo C model, no ROS and no JAX: inverse kinematics for a site and the
scripted pick-and-place expert built on it. The sim robot's demonstrator, the end-effector teleop
and the tests use it; it sits beside `envs` and `models` and imports neither."""
