#!/usr/bin/env bash
# Idempotent setup of a dedicated virtualenv for gym-hil (pins mujoco<3.9, so it
# cannot share the project's .venv which has mujoco 4.x).
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
VENV="$HERE/.venv-gym-hil"

# A working Python 3.12: $PYTHON, else python3.12 on PATH, else uv's, else pyenv's (a pyenv shim
# for a version that is installed but not selected fails --version, so every candidate is tried).
find_py312() {
  local p
  for p in "${PYTHON:-}" "$(command -v python3.12 || true)" "$(uv python find 3.12 2>/dev/null || true)" \
           "$(pyenv prefix 3.12 2>/dev/null | head -1 || true)/bin/python3.12"; do
    if [ -n "$p" ] && [ -x "$p" ] && "$p" -c 'import sys; assert sys.version_info[:2] == (3, 12)' 2>/dev/null; then
      echo "$p"; return 0
    fi
  done
  return 1
}

PY="$(find_py312)" || { echo "error: no Python 3.12 found (set PYTHON=/path/to/python3.12)" >&2; exit 1; }
echo "using python: $PY"

if [ ! -x "$VENV/bin/python" ]; then
  uv venv --python "$PY" "$VENV"
fi
# gym-hil does not need torch for the sim itself; its deps are mujoco<3.9,
# gymnasium, numpy, etc. --upgrade-strategy default: no-op if already satisfied.
uv pip install --python "$VENV/bin/python" gym-hil numpy
"$VENV/bin/python" -c "import gym_hil, mujoco, numpy; from importlib.metadata import version; print('gym-hil', version('gym-hil'), 'mujoco', mujoco.__version__, 'numpy', numpy.__version__)"
