# @package ai.data_store
# CSV (one file per episode, one column per joint, images as PNG files); layout in docs/data_collection.md.
format: CSV
base_path: outputs/datasets/${robot.name}_csv
episode_index: true
fps: 30
metadata:
  robot_type: ${robot.name}
  task: reach the target
  operator: scripted
storage:
  type: LOCAL           # CLOUD: also set url (s3://bucket/prefix); see lerobot_s3.yaml
  url: ""
