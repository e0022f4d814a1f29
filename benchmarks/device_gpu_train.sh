#!/usr/bin/env bash
# Time to 95% at level 3 on the GPU machine (16 cores for physics, policy and update on the GPU),
# one run per env count.  Carry .whl (wheels, as benchmarks/device_seed_sweep.sh).
# Usage: OUT=... bash benchmarks/device_gpu_train.sh <minutes> <seed> <num_envs> [<num_envs> ...]
set -uo pipefail
MIN=${1:-2}; SEED=${2:-1}; shift 2
export PYTHONUNBUFFERED=1
unset MUJOCO_GL
SITE=${SITE:-/tmp/site}
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target $SITE .whl/core/*.whl 2>&1 | grep -v -i -E "warn|target directory" | head -5
export PYTHONPATH=$SITE:$PWD
python3 -c "import matplotlib.pyplot" 2>/dev/null || python3 -m pip install -q --no-index --no-deps --target $SITE .whl/fb/*.whl 2>&1 | grep -v -i warn | head -3
python3 -c "import lerobot_grasp.scripts.train, mujoco, torch; print('imports ok', torch.cuda.is_available())" || exit 3
mkdir -p /tmp/gpu
for n in "$@"; do
  d=/tmp/gpu/envs$n
  timeout $((MIN * 60 + 120)) python3 -m lerobot_grasp.scripts.train --config_path=configs/grasp_cube_ppo.yaml --policy.device=cuda \
    --num_envs=$n --seed=$SEED --max_minutes=$MIN --target_success=0.95 --eval_freq=5 --eval_episodes=200 \
    --progress_bar=false --output_dir=$d > /tmp/gpu/log$n.txt 2>&1
  echo "== $n envs: $(grep -E "stopped|Error" /tmp/gpu/log$n.txt | tail -1 | cut -c1-400)"
  grep -E "eval" /tmp/gpu/log$n.txt | tail -3 | cut -c1-160
  mkdir -p $OUT/envs$n
  cp $d/train_summary.json $d/checkpoints/last/training_state/trainer_state.json /tmp/gpu/log$n.txt $OUT/envs$n/ 2>/dev/null
done
