#!/usr/bin/env bash
# The whole test suite (same bootstrap as run.sh). Extra arguments go to pytest.
set -euo pipefail
ROOT="$(cd "$(dirname "$0")" && pwd)"
source "$ROOT/scripts/bootstrap.sh"
cd "$ROOT"
# Headless Chromium for the MLflow UI browser test (Debian's package); skipped where apt is unusable.
if ! command -v chromium >/dev/null 2>&1 && command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
  echo "[bootstrap] installing Debian's chromium (MLflow UI test)" >&2
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium >/dev/null 2>&1 \
    || { apt-get update -q >/dev/null 2>&1 && DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium >/dev/null 2>&1; } \
    || echo "[bootstrap] chromium not installed: the browser test will be skipped" >&2
fi
export MUJOCO_GL="${MUJOCO_GL:-egl}" PYOPENGL_PLATFORM="${PYOPENGL_PLATFORM:-egl}"
# Test files run in parallel, one per core (at most 4: each worker holds its own JAX/torch, ~2-3 GiB);
# a file stays on one worker so its module fixtures are built once, longest file first (the order
# tests/conftest.py gives from earlier runs' times). `-n 0` runs serially.
workers="$(nproc)"
# a container's CPU quota can be below the cores nproc sees
if read -r quota period 2>/dev/null < /sys/fs/cgroup/cpu.max && [ "$quota" != max ]; then
  cap=$(( (quota + period - 1) / period )); [ "$cap" -lt "$workers" ] && workers="$cap"
fi
[ "$workers" -gt 4 ] && workers=4
exec "$ROOT/.venv/bin/python" -m pytest -n "$workers" --dist loadfile --no-loadscope-reorder "$@"
