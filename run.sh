#!/usr/bin/env bash
# Main job. `./run.sh` runs the embedded default (infer.py's defaults); `./run.sh --config X.pbtxt`
# runs a preset, dispatching on its operation_mode; any other arguments are Hydra overrides for infer.py.
set -euo pipefail
ROOT="$(cd "$(dirname "$0")" && pwd)"
source "$ROOT/scripts/bootstrap.sh"
cd "$ROOT"
exec "$ROOT/.venv/bin/python" -m joshua "$@"
