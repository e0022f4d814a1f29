#!/usr/bin/env bash
# Idempotent set-up: installs uv if missing, finds Python 3.12, syncs the locked environment.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v uv >/dev/null 2>&1 && ! python3 -m uv --version >/dev/null 2>&1; then
  echo "[bootstrap] installing uv with pip"
  python3 -m pip install --quiet --disable-pip-version-check uv
fi
if command -v uv >/dev/null 2>&1; then UV=(uv); else UV=(python3 -m uv); fi

find_python312() {
  if python3.12 --version >/dev/null 2>&1; then command -v python3.12; return; fi
  for p in "$(pyenv root 2>/dev/null || echo "$HOME/.pyenv")"/versions/3.12*/bin/python3.12 /usr/bin/python3.12 /usr/local/bin/python3.12; do
    if [ -x "$p" ] && "$p" --version >/dev/null 2>&1; then echo "$p"; return; fi
  done
  "${UV[@]}" python find 3.12 2>/dev/null && return
  echo "no Python 3.12 found: install it (lerobot >= 0.5 needs Python 3.12)" >&2
  return 1
}
PY=$(find_python312)
export UV_PYTHON="$PY"
echo "[bootstrap] python: $PY; syncing .venv from uv.lock"
"${UV[@]}" sync --frozen --all-extras --quiet
