#!/usr/bin/env bash
# Sourced by run.sh and test.sh: make .venv with Python 3.12 and install the project into it when
# missing or when pyproject.toml / constraints.txt changed since the last install.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
STAMP="$VENV/.joshua-install-stamp"

find_python312() {
  if command -v python3.12 >/dev/null 2>&1 && python3.12 -c 'import sys' >/dev/null 2>&1; then
    command -v python3.12; return
  fi
  if command -v pyenv >/dev/null 2>&1; then   # pyenv shims need a version selected
    local v; v="$(pyenv versions --bare 2>/dev/null | grep -E '^3\.12(\.|$)' | tail -n 1 || true)"
    if [ -n "$v" ]; then echo "$(pyenv root)/versions/$v/bin/python3.12"; return; fi
  fi
  for p in "$HOME"/.pyenv/versions/3.12*/bin/python3.12 /usr/bin/python3.12 /usr/local/bin/python3.12; do
    [ -x "$p" ] && { echo "$p"; return; }
  done
  echo "error: Python 3.12 not found (install python3.12; lerobot 0.6.1 needs >= 3.12)" >&2
  return 1
}

wanted="$(cat "$ROOT/pyproject.toml" "$ROOT/constraints.txt" | sha256sum | cut -d' ' -f1)"
if [ ! -x "$VENV/bin/python" ]; then
  py="$(find_python312)"
  echo "[bootstrap] creating .venv with $py" >&2
  "$py" -m venv "$VENV"
fi
if [ "$(cat "$STAMP" 2>/dev/null || true)" != "$wanted" ]; then
  echo "[bootstrap] installing joshua[all] into .venv (first time: several minutes, torch is large)" >&2
  "$VENV/bin/python" -m pip install -q --upgrade pip
  "$VENV/bin/python" -m pip install -q -c "$ROOT/constraints.txt" -e "$ROOT[all]"
  echo "$wanted" > "$STAMP"
fi
export PATH="$VENV/bin:$PATH"
