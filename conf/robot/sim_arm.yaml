# The simulated 6-DoF arm + gripper (joshua/envs/assets/sim_arm.xml), as the robot config sees it.
name: sim_arm
mjcf: joshua/envs/assets/sim_arm.xml
joint_state_topic: /joint_states
command_topic: /action_commands   # the inference node's default ai.model.output_topic; teleop publishes here too
sim:   # what the simulated robot (joshua/ros/sim_robot.py) adds: the goal marker, for policies that observe it
  target_topic: /target_position   # geometry_msgs/PointStamped, published with every joint state
  target_period_s: 0               # > 0: move the marker to a random spot in the box below this often
  target_low: [0.25, -0.3, 0.05]   # the reach task's randomize_target box (conf/task/reach.yaml)
  target_high: [0.55, 0.3, 0.35]
  seed: 0
joints:
  - {name: shoulder_pan,  lower: -3.1416, upper: 3.1416, max_velocity: 3.0, default_position: 0.0}
  - {name: shoulder_lift, lower: -1.5708, upper: 1.5708, max_velocity: 3.0, default_position: 0.3}
  - {name: elbow,         lower: -2.6180, upper: 2.6180, max_velocity: 3.0, default_position: 1.7}
  - {name: wrist_1,       lower: -3.1416, upper: 3.1416, max_velocity: 4.0, default_position: 1.14}
  - {name: wrist_2,       lower: -1.5708, upper: 1.5708, max_velocity: 4.0, default_position: 0.0}
  - {name: wrist_3,       lower: -3.1416, upper: 3.1416, max_velocity: 4.0, default_position: 0.0}
  - {name: gripper,       lower: 0.0,     upper: 0.04,   max_velocity: 0.2, default_position: 0.04}
cameras:
  - {name: front, topic: /camera/front/image_raw, width: 128, height: 128, encoding: rgb8, fps: 30}
  - {name: wrist, topic: /camera/wrist/image_raw, width: 128, height: 128, encoding: rgb8, fps: 30}
