#!/usr/bin/env python
"""Record teleoperated episodes: `python record.py robot=sim_arm data_store=lerobot` (Hydra overrides)
or `python record.py --config conf/presets/record_sim_lerobot.pbtxt`. See docs/data_collection.md."""

import sys

from joshua.cli import main

if __name__ == "__main__":
    sys.exit(main(config_name="record"))
