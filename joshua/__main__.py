"""`python -m joshua` (what ./run.sh calls): infer.py's defaults, or `--config X.pbtxt` for any mode."""

import sys

from joshua.cli import main

sys.exit(main())
