#!/usr/bin/env bash
# Idempotent setup of a dedicated virtualenv for gym-hil (pins mujoco<3.9, so it
# cannot share the project's .venv which has mujoco 4.x).
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
VENV="$HERE/.venv-gym-hil"

find_py312() {
  if python3.12 --version >/dev/null 2>&1; then command -v python3.12; return 0; fi
  local p
  for p in /root/.pyenv/versions/3.12*/bin/python3.12; do
    if [ -x "$p" ] && "$p" --version >/dev/null 2>&1; then echo "$p"; return 0; fi
  done
  uv python find 3.12 2>/dev/null && return 0
  return 1
}

PY="$(find_py312)" || { echo "error: no python3.12 found" >&2; exit 1; }
echo "using python: $PY"

if [ ! -x "$VENV/bin/python" ]; then
  uv venv --python "$PY" "$VENV"
fi
# gym-hil does not need torch for the sim itself; its deps are mujoco<3.9,
# gymnasium, numpy, etc. --upgrade-strategy default: no-op if already satisfied.
uv pip install --python "$VENV/bin/python" gym-hil numpy
"$VENV/bin/python" -c "import gym_hil, mujoco, numpy; from importlib.metadata import version; print('gym-hil', version('gym-hil'), 'mujoco', mujoco.__version__, 'numpy', numpy.__version__)"
