# @package ai.data_store
# LeRobot v3.0 dataset, written by LeRobot itself; loads with LeRobotDataset(repo_id, root=base_path).
format: LEROBOT
repo_id: local/${robot.name}_demos
base_path: outputs/datasets/${robot.name}_lerobot
episode_index: true
fps: 30
video_codec: ""          # "" = LeRobot's default (libsvtav1); h264 is ~2x cheaper on a small CPU
use_images: false        # true: PNG frames instead of MP4 video (lossless, larger)
metadata:
  robot_type: ${robot.name}
  task: reach the target
  operator: scripted
storage:
  type: LOCAL           # CLOUD: also set url (s3://bucket/prefix); see lerobot_s3.yaml
  url: ""
