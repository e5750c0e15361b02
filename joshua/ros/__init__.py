"""ROS 2 side of JOSHUA: message conversion (io), latest-input cache (sync), QoS defaults (qos), the
generic inference node (inference_node; its parts: inputs, schedule, commands, diagnostics) and the
guarded model call it shares with the dry run (cycle), the simulated MuJoCo robot (sim_robot),
teleoperation and the data-collection recorder node.

This package is the edge: it imports models, data, envs, control and config; none of them imports
it, and it never imports the runners above it (`joshua.inference`, `joshua.recording`,
`joshua.evaluate`). docs/architecture.md has the whole contract.

Importing this package does not import rclpy; each module imports it where it needs it, so the
config and model code stay usable on machines without ROS 2.
"""
