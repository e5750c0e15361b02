# @package _global_
# record.py: the same demonstrations without cameras, with the box pose and the goal as
# observation.environment_state — for a policy that sees the world state instead of images (a
# diagnostic of the imitation loop apart from vision; docs/imitation.md):
#   python record.py experiment=record_pick_place_state
defaults:
  - record_pick_place

robot:
  cameras: []

ai:
  data_store:
    base_path: outputs/datasets/pick_place_state_demos
    environment_state:   # the sim robot's topics (conf/robot/sim_arm_pick_place.yaml), in this order
      - {topic: /object_pose, msg_type: std_msgs/Float64MultiArray,
         names: [box_x, box_y, box_z, box_qw, box_qx, box_qy, box_qz]}
      - {topic: /target_position, msg_type: geometry_msgs/PointStamped, names: [goal_x, goal_y, goal_z]}
