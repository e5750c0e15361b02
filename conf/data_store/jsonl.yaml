# @package ai.data_store
# JSON Lines (one object per frame, images as PNG files); layout in docs/data_collection.md.
format: JSONL
base_path: outputs/datasets/${robot.name}_jsonl
episode_index: true
fps: 30
metadata:
  robot_type: ${robot.name}
  task: reach the target
  operator: scripted
storage:
  type: LOCAL           # CLOUD: also set url (s3://bucket/prefix); see lerobot_s3.yaml
  url: ""
