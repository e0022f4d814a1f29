#!/usr/bin/env bash
# PPO on the GPU machine (16 cores + 1 GPU): install carried wheels, train, copy results to $OUT.
# Usage: OUT=... bash benchmarks/device_train.sh <seed> <max_minutes> [extra lerobot-grasp-train flags]
set -uo pipefail
SEED=${1:-1}; MIN=${2:-8}; shift 2 || true
SITE=${SITE:-/tmp/site}
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target $SITE .whl/core/*.whl 2>&1 | grep -v -i -E "warn|target directory" | head -5
export PYTHONPATH=$SITE:$PWD PYTHONUNBUFFERED=1
unset MUJOCO_GL
python3 -c "import matplotlib.pyplot" 2>/dev/null || python3 -m pip install -q --no-index --no-deps --target $SITE .whl/fb/*.whl 2>&1 | grep -v -i warn | head -3
python3 -c "import lerobot_grasp.scripts.train, mujoco, torch; print('imports ok, cuda', torch.cuda.is_available())" || exit 3
RUN=/tmp/run_seed$SEED
python3 -m lerobot_grasp.scripts.train --config_path=configs/grasp_cube_ppo.yaml --policy.device=cuda \
  --seed=$SEED --max_minutes=$MIN --target_success=0.95 --eval_freq=5 --eval_episodes=200 --progress_bar=false \
  --output_dir=$RUN "$@" 2>&1 | grep -v -i warn | tail -60
cp $RUN/train_summary.json $OUT/train_summary_seed$SEED.json 2>/dev/null
cp $RUN/learning_curve.png $OUT/learning_curve_seed$SEED.png 2>/dev/null
cp $RUN/checkpoints/last/training_state/trainer_state.json $OUT/trainer_state_seed$SEED.json 2>/dev/null
tar -C $RUN/checkpoints/last -czf $OUT/policy_seed$SEED.tgz pretrained_model 2>/dev/null
ls -la $OUT
