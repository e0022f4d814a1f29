#!/usr/bin/env bash
# DAgger distillation (issue 17) on the GPU machine: the grasp_vision student on CUDA, MuJoCo on the cores.
#
#   run call (carry=[".device_wheels"]):  bash benchmarks/device/distill_gpu.sh --num_envs=256 --max_minutes=7
#
# Installs the carried wheels (benchmarks/device/run.sh), picks an offscreen GL (EGL, else OSMesa),
# runs lerobot-grasp-distill into $RUN (its DAgger data stay there: gigabytes) under a LIMIT_S
# timeout, and copies the student, history.json and learning_curve.png to $OUT/distill_gpu.
set -uo pipefail
export OUT=${OUT:-/tmp/out}
RUN=${RUN:-/tmp/distill_gpu}
# An NVIDIA image may ship the EGL vendor library (libEGL_nvidia) without libglvnd's libEGL.so.1:
# carry glvnd's loader libraries in .device_wheels/glvnd (copied from any Linux with libglvnd).
[ -d .device_wheels/glvnd ] && export LD_LIBRARY_PATH=$PWD/.device_wheels/glvnd${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
MUJOCO_GL=egl PYOPENGL_PLATFORM=egl bash benchmarks/device/run.sh python3 -c "print('installed')" || exit 3
export SKIP_INSTALL=1
for gl in egl osmesa; do
  if MUJOCO_GL=$gl PYOPENGL_PLATFORM=$gl bash benchmarks/device/run.sh python3 -c \
      "import mujoco; c = mujoco.GLContext(64, 64); c.make_current(); print('GL ok')" > /tmp/gl_$gl.log 2>&1; then
    export MUJOCO_GL=$gl PYOPENGL_PLATFORM=$gl; break
  fi
done
echo "== MUJOCO_GL=${MUJOCO_GL:-none}"
[ -n "${MUJOCO_GL:-}" ] || { tail -n 3 /tmp/gl_*.log >&2; echo "no offscreen GL on this machine" >&2; exit 4; }
timeout "${LIMIT_S:-500}" bash benchmarks/device/run.sh -m lerobot_grasp.scripts.distill --output_dir="$RUN" \
  --policy.device=cuda "$@"
rc=$?
mkdir -p "$OUT/distill_gpu"
cp -rL "$RUN/checkpoints/last/pretrained_model" "$OUT/distill_gpu/" 2>/dev/null
cp "$RUN/history.json" "$RUN/learning_curve.png" "$OUT/distill_gpu/" 2>/dev/null
nvidia-smi --query-gpu=name,memory.used --format=csv 2>/dev/null
exit $rc
