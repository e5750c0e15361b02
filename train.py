#!/usr/bin/env python
"""Train a policy: `python train.py task=ant backend=mjx` (Hydra overrides; `-m` for sweeps)
or `python train.py --config <system_config.pbtxt>` to reproduce a run."""

import sys

from joshua.cli import main

if __name__ == "__main__":
    sys.exit(main(config_name="train"))
