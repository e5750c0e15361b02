"""Data collection: record teleoperated episodes into LeRobot / HF datasets / Parquet / CSV / JSONL.

`episodes` (frame, buffer, writer interface) → `writers/` (one per format) → `storage` (durable
local writes, upload to fsspec URLs) → `recorder.run_recording` (the DATA_COLLECTION runner).
"""
