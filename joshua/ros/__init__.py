"""ROS 2 side of JOSHUA: message conversion (io), latest-input cache (sync), QoS defaults (qos), the
generic inference node (inference_node), the simulated MuJoCo robot (sim_robot), teleoperation and
the data-collection recorder node.

Importing this package does not import rclpy; each module imports it where it needs it, so the
config and model code stay usable on machines without ROS 2.
"""
