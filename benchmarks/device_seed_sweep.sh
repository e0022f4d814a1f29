#!/usr/bin/env bash
# Seed sweep on the GPU machine's CPUs: up to 8 PPO runs of configs/grasp_cube_ppo_cpu.yaml at once,
# each pinned to 2 cores (taskset; LEROBOT_GRASP_THREADS=2, OMP_NUM_THREADS=2), policy on the CPU
# as on the 2-core machine.  Carry .whl (wheels, as benchmarks/device_stack_ft.sh).
#
# Usage: OUT=... bash benchmarks/device_seed_sweep.sh <minutes> <seed> [<seed> ...]
# $OUT gets sweep.tgz: per seed checkpoints/best/pretrained_model, train_summary.json and the
# trainer history; judge each shipped checkpoint with lerobot-eval on the 2-core machine:
#   python benchmarks/bench_seed_sweep.py --from-device FILES_AT/sweep.tgz ...
set -uo pipefail
MIN=${1:-8}; shift
SEEDS=("$@")
export PYTHONUNBUFFERED=1
unset MUJOCO_GL
SITE=${SITE:-/tmp/site}
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target $SITE .whl/core/*.whl 2>&1 | grep -v -i -E "warn|target directory" | head -5
export PYTHONPATH=$SITE:$PWD
python3 -c "import matplotlib.pyplot" 2>/dev/null || python3 -m pip install -q --no-index --no-deps --target $SITE .whl/fb/*.whl 2>&1 | grep -v -i warn | head -3
python3 -c "import lerobot_grasp.scripts.train, mujoco; from torch.utils.tensorboard import SummaryWriter; print('imports ok')" || exit 3
nproc
mkdir -p /tmp/sweep
k=0
for s in "${SEEDS[@]}"; do
  cores="$((2 * k)),$((2 * k + 1))"
  LEROBOT_GRASP_THREADS=2 OMP_NUM_THREADS=2 MKL_NUM_THREADS=2 taskset -c "$cores" \
    timeout $((${MIN%.*} * 60 + 120)) python3 -m lerobot_grasp.scripts.train --config_path=configs/grasp_cube_ppo_cpu.yaml \
    --seed="$s" --max_minutes="$MIN" --target_success="${TARGET:-0.98}" --eval_freq=5 --eval_episodes="${EVAL_EPISODES:-200}" \
    --progress_bar=false --output_dir=/tmp/sweep/seed$s > /tmp/sweep/log$s.txt 2>&1 &
  k=$((k + 1))
done
wait
files=()
for s in "${SEEDS[@]}"; do
  d=/tmp/sweep/seed$s
  grep -E "eval|stopped" /tmp/sweep/log$s.txt | grep -v -i warn | tail -2
  cp $d/checkpoints/last/training_state/trainer_state.json $d/trainer_state.json 2>/dev/null
  [ -e $d/checkpoints/best ] && files+=(seed$s/checkpoints/best/pretrained_model)
  files+=(seed$s/train_summary.json seed$s/trainer_state.json log$s.txt)
done
tar -chzf $OUT/sweep.tgz -C /tmp/sweep "${files[@]}" 2>&1 | tail -3
ls -la $OUT
