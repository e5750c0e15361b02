#!/usr/bin/env python
"""Closed-loop evaluation: `python eval.py model=ppo_pick_place ai.model.checkpoint=<run>
ai.evaluation.episodes=100` runs episodes of the model against the simulated robot through the
ROS 2 node and reports the success rate (docs/evaluation.md)."""

import sys

from joshua.cli import main

if __name__ == "__main__":
    sys.exit(main(config_name="eval"))
