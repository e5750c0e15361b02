"""Data collection: record teleoperated episodes into LeRobot / HF datasets / Parquet / CSV / JSONL.

`episodes` (frame, buffer, writer interface) → `writers/` (one per format) → `storage` (durable
local writes, upload to fsspec URLs) → `recorder` (the recording session). The ROS 2 recorder node
drives a session; `joshua.recording` (the DATA_COLLECTION runner) starts both. Nothing here imports
ROS 2.
"""
