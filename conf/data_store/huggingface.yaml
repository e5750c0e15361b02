# @package ai.data_store
# Hugging Face datasets (one Arrow file per episode; datasets.Dataset.from_file); layout in docs/data_collection.md.
format: HUGGINGFACE
base_path: outputs/datasets/${robot.name}_huggingface
episode_index: true
fps: 30
metadata:
  robot_type: ${robot.name}
  task: reach the target
  operator: scripted
storage:
  type: LOCAL           # CLOUD: also set url (s3://bucket/prefix); see lerobot_s3.yaml
  url: ""
