# @package ai.data_store
# LeRobot dataset recorded locally and uploaded episode by episode to S3 (or any S3-compatible store).
# Credentials come from the usual AWS environment/config; options are fsspec/s3fs arguments.
defaults:
  - lerobot
  - _self_
# its own local folder: the local preset's would mix two datasets' episodes in one place
base_path: outputs/datasets/${robot.name}_lerobot_s3
storage:
  type: CLOUD
  # a url ending in "/" is where datasets live: each goes under its own name (base_path's last folder),
  # e.g. s3://joshua-datasets/sim_arm_lerobot; a url without it is taken as the dataset's own prefix.
  # The uploader refuses a prefix that holds another dataset (.joshua/dataset.json names its owner).
  url: s3://joshua-datasets/
  options:
    client_kwargs.endpoint_url: http://127.0.0.1:9000   # e.g. MinIO; drop for AWS S3
upload_retries: 5
