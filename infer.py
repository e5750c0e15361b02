#!/usr/bin/env python
"""Run a model on the robot: `python infer.py model=random_noise robot=sim_arm` (Hydra overrides)
or `python infer.py --config conf/presets/random_noise_test.pbtxt`."""

import sys

from joshua.cli import main

if __name__ == "__main__":
    sys.exit(main(config_name="infer"))
