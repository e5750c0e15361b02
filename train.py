#!/usr/bin/env python
"""Train a policy: `python train.py task=ant backend=mjx` (Hydra overrides; `-m` for sweeps)
or `python train.py --config <system_config.pbtxt>` to reproduce a run."""

import os
import sys

if not os.environ.get("DISPLAY"):
    # Headless: videos (viewer=video) render through EGL. MuJoCo and PyOpenGL pick their GL
    # platform when first imported, so this must precede every import that may load them.
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

from joshua.cli import main  # noqa: E402 - after the GL platform is chosen

if __name__ == "__main__":
    try:
        sys.exit(main(config_name="train"))
    except KeyboardInterrupt:
        # The tracker has marked the run KILLED on the way out; a traceback would only bury that.
        print("train.py: interrupted (Ctrl-C); the MLflow run is marked KILLED, the last saved "
              "checkpoint is in the run dir (resume=<run dir> continues it)", file=sys.stderr)
        sys.exit(130)
