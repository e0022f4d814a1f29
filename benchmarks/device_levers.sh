#!/usr/bin/env bash
# Sample-efficiency levers on the GPU machine's CPUs: up to 8 PPO runs at once, each pinned to 2
# cores (taskset; LEROBOT_GRASP_THREADS=2, OMP_NUM_THREADS=2) with the policy on the CPU, i.e. 8
# copies of the 2-core set-up.  Carry .whl (wheels, as benchmarks/device_seed_sweep.sh).
#
# Usage: OUT=... bash benchmarks/device_levers.sh <minutes> "<tag> <seed> [--flag=value ...]" ...
#   e.g. bash benchmarks/device_levers.sh 6 "base 1" "envs256 1 --num_envs=256"
# Every run: configs/grasp_cube_ppo_cpu.yaml --target_success=0.98 --eval_freq=5
# --eval_episodes=${EVAL_EPISODES:-200}.  $OUT gets levers.tgz (per run train_summary.json and
# the trainer history); summarise with  python benchmarks/bench_levers.py FILES_AT/levers.tgz
set -uo pipefail
MIN=${1:-6}; shift
export PYTHONUNBUFFERED=1
unset MUJOCO_GL
SITE=${SITE:-/tmp/site}
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target $SITE .whl/core/*.whl 2>&1 | grep -v -i -E "warn|target directory" | head -5
export PYTHONPATH=$SITE:$PWD
python3 -c "import matplotlib.pyplot" 2>/dev/null || python3 -m pip install -q --no-index --no-deps --target $SITE .whl/fb/*.whl 2>&1 | grep -v -i warn | head -3
python3 -c "import lerobot_grasp.scripts.train, mujoco; from torch.utils.tensorboard import SummaryWriter; print('imports ok')" || exit 3
echo "cores: $(nproc)"
mkdir -p /tmp/levers
k=0
tags=()
for spec in "$@"; do
  read -r tag seed extra <<< "$spec"
  tags+=("$tag")
  cores="$((2 * k)),$((2 * k + 1))"
  # shellcheck disable=SC2086
  LEROBOT_GRASP_THREADS=2 OMP_NUM_THREADS=2 MKL_NUM_THREADS=2 taskset -c "$cores" \
    timeout $((MIN * 60 + 90)) python3 -m lerobot_grasp.scripts.train --config_path=configs/grasp_cube_ppo_cpu.yaml \
    --seed="$seed" --max_minutes="$MIN" --target_success="${TARGET:-0.98}" --eval_freq=5 --eval_episodes="${EVAL_EPISODES:-200}" \
    --progress_bar=false --output_dir=/tmp/levers/$tag $extra > /tmp/levers/$tag.log 2>&1 &
  k=$((k + 1))
done
wait
files=()
for tag in "${tags[@]}"; do
  d=/tmp/levers/$tag
  echo "== $tag: $(grep -E "stopped|Error" /tmp/levers/$tag.log | tail -1 | cut -c1-300)"
  cp $d/checkpoints/last/training_state/trainer_state.json $d/trainer_state.json 2>/dev/null
  files+=($tag/train_summary.json $tag/trainer_state.json $tag.log)
done
tar -czf $OUT/levers.tgz -C /tmp/levers "${files[@]}" 2>&1 | tail -3
