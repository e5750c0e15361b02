# @package ai.data_store
# Parquet (one file per episode, images as PNG bytes); layout in docs/data_collection.md.
format: PARQUET
base_path: outputs/datasets/${robot.name}_parquet
episode_index: true
fps: 30
metadata:
  robot_type: ${robot.name}
  task: reach the target
  operator: scripted
storage:
  type: LOCAL           # CLOUD: also set url (s3://bucket/prefix); see lerobot_s3.yaml
  url: ""
