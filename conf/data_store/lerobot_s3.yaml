# @package ai.data_store
# LeRobot dataset recorded locally and uploaded episode by episode to S3 (or any S3-compatible store).
# Credentials come from the usual AWS environment/config; options are fsspec/s3fs arguments.
defaults:
  - lerobot
  - _self_
storage:
  type: CLOUD
  url: s3://joshua-datasets/${robot.name}_lerobot
  options:
    client_kwargs.endpoint_url: http://127.0.0.1:9000   # e.g. MinIO; drop for AWS S3
upload_retries: 5
