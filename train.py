#!/usr/bin/env python
"""Train a policy: `python train.py task=ant backend=mjx` (Hydra overrides; `-m` for sweeps)
or `python train.py --config <system_config.pbtxt>` to reproduce a run."""

import sys

from joshua.cli import main

if __name__ == "__main__":
    try:
        sys.exit(main(config_name="train"))
    except KeyboardInterrupt:
        # The tracker has marked the run KILLED on the way out; a traceback would only bury that.
        print("train.py: interrupted (Ctrl-C); the MLflow run is marked KILLED, the last saved "
              "checkpoint is in the run dir (resume=<run dir> continues it)", file=sys.stderr)
        sys.exit(130)
