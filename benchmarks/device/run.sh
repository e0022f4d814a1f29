#!/usr/bin/env bash
# Run one benchmark (or any command) on the GPU machine, from a fresh clone.
#
#   here:       python benchmarks/device/fetch_wheels.py       # -> .device_wheels/ (pinned by uv.lock)
#   on device:  bash benchmarks/device/run.sh benchmarks/bench_batched.py --num-envs 512 --json '$OUT/b.json'
#               (run call: carry=[".device_wheels"]; see docs/BENCHMARKS.md, "Running on the GPU machine")
#
# Installs the carried wheels (no network, no dependency resolution: exactly the pinned set) into
# $SITE, puts them on PYTHONPATH behind the checkout (so the carried code is what runs; the project
# wheel gives the console scripts, lerobot-grasp-train etc., in $SITE/bin), prints the machine and the
# versions, then runs:  <file.py> [args]  ->  python3 file.py args;  -m <module> [args]  ->  python3 -m
# module args;  anything else  ->  that command.  Outputs go under $OUT (default /tmp/out).
set -euo pipefail
[ $# -ge 1 ] || { sed -n '2,13p' "$0"; exit 2; }
PY=${PY:-python3}
WHEELS=${WHEELS:-.device_wheels}
SITE=${SITE:-/tmp/site}
export OUT=${OUT:-/tmp/out}
mkdir -p "$OUT"
ls "$WHEELS"/*.whl > /dev/null 2>&1 || {
  echo "no wheels in $WHEELS: run 'python benchmarks/device/fetch_wheels.py' in the checkout and carry $WHEELS" >&2; exit 2; }
if [ -z "${SKIP_INSTALL:-}" ]; then
  "$PY" -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target "$SITE" "$WHEELS"/*.whl \
    2>&1 | { grep -v -i -E "warn|target directory" || true; }
fi
export PYTHONPATH=$PWD:$SITE${PYTHONPATH:+:$PYTHONPATH} PATH=$SITE/bin:$PATH PYTHONUNBUFFERED=1
echo "== $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'); $(nvidia-smi -L 2>/dev/null | head -1 || echo 'no GPU')"
"$PY" -c "import lerobot_grasp, lerobot, mujoco, gymnasium, numpy, torch; print('== lerobot_grasp', lerobot_grasp.__version__, '| lerobot', lerobot.__version__, '| mujoco', mujoco.__version__, '| gymnasium', gymnasium.__version__, '| numpy', numpy.__version__, '| torch', torch.__version__, '| cuda', torch.cuda.is_available())" \
  || { echo "imports failed: is $WHEELS complete? (python benchmarks/device/fetch_wheels.py --check)" >&2; exit 3; }
case "$1" in
  *.py) exec "$PY" "$@" ;;
  -m) shift; exec "$PY" -m "$@" ;;
  *) exec "$@" ;;
esac
