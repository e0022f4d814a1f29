#!/usr/bin/env bash
# StackBlocks PPO on the GPU machine (16 cores + 1 GPU): install the carried wheels, train (or
# resume) with configs/stack_blocks_ppo.yaml, evaluate with lerobot-grasp-eval, copy to $OUT.
#
# Usage: OUT=... bash benchmarks/device_stack.sh <seed> <minutes> [resume] [extra lerobot-grasp-train flags]
#   call 1:  bash benchmarks/device_stack.sh 1 8
#   call 2:  bash benchmarks/device_stack.sh 1 8 resume
#            (same warm machine: continues /tmp/stack_seed<seed>; fresh machine: copy call 1's
#             $OUT/stack_run_seed<seed>.tgz to outputs/ in the checkout and carry it:
#             carry=["outputs/stack_run_seed<seed>.tgz"])
# <minutes> is the training budget of this call; installing (~0.5 min) and the final evaluation
# (~1 min) come on top, so 8 fits a 10-minute call.
# $OUT gets: train_summary_seed<s>.json, trainer_state_seed<s>.json (history: per-iteration
# success/grasp/lift per level, eval_success, bc_loss...), learning_curve_seed<s>.png,
# eval_seed<s>/{report.md,eval_info.json,eval.png} (lerobot-grasp-eval, 200 held-out episodes per
# level, from scratch), policy_seed<s>.tgz (pretrained_model: what policies/stack_blocks_ppo ships)
# and stack_run_seed<s>.tgz (the last checkpoint + logs, for resuming; ~10 MB).
set -uo pipefail
# (Local dry run: SKIP_INSTALL=1 PY=.venv/bin/python DEVICE=cpu OUT=/tmp/o bash benchmarks/device_stack.sh 1 0.5 --num_envs=16)
SEED=${1:-1}; MIN=${2:-8}; shift 2 || true
MODE=""; if [ "${1:-}" = "resume" ]; then MODE=resume; shift; fi
PY=${PY:-python3}; DEVICE=${DEVICE:-cuda}
if [ -z "${SKIP_INSTALL:-}" ]; then
  $PY -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site .whl/*.whl || exit 1
  export PYTHONPATH=/tmp/site:$PWD MUJOCO_GL=glfw
fi
export PYTHONUNBUFFERED=1
RUN=${RUN:-/tmp/stack_seed$SEED}
TRAIN=($PY -m lerobot_grasp.scripts.train --progress_bar=false --output_dir=$RUN --max_minutes=$MIN)
if [ "$MODE" = "resume" ]; then
  if [ ! -e $RUN/checkpoints/last ]; then
    TGZ=outputs/stack_run_seed$SEED.tgz
    [ -f "$TGZ" ] || { echo "resume: neither $RUN nor a carried $TGZ exists"; exit 2; }
    mkdir -p $RUN && tar -C $RUN -xzf "$TGZ" || exit 1
  fi
  "${TRAIN[@]}" --resume=true "$@" 2>&1 | grep -v -i warn | tail -40
else
  rm -rf $RUN
  "${TRAIN[@]}" --config_path=configs/stack_blocks_ppo.yaml --policy.device=$DEVICE --seed=$SEED \
    --target_success=0.9 --eval_freq=25 "$@" 2>&1 | grep -v -i warn | tail -40
fi
LAST=$(readlink -f $RUN/checkpoints/last)
[ -d "$LAST" ] || { echo "no checkpoint in $RUN"; exit 1; }
$PY -m lerobot_grasp.scripts.eval --policy.path=$LAST/pretrained_model --policy.device=$DEVICE \
  --env.type=stack_blocks --suite=levels --n_episodes=${EVAL_EPISODES:-200} --output_dir=$OUT/eval_seed$SEED 2>&1 | grep -v -i warn | tail -12
cp $RUN/train_summary.json $OUT/train_summary_seed$SEED.json 2>/dev/null
cp $RUN/learning_curve.png $OUT/learning_curve_seed$SEED.png 2>/dev/null
cp $LAST/training_state/trainer_state.json $OUT/trainer_state_seed$SEED.json 2>/dev/null
tar -C $LAST -czf $OUT/policy_seed$SEED.tgz pretrained_model
# Resumable run: only the last checkpoint (and `last`), the logs and the curve.
NAME=$(basename $LAST)
tar -C $RUN -czf $OUT/stack_run_seed$SEED.tgz checkpoints/$NAME checkpoints/last train_summary.json \
  learning_curve.png tensorboard 2>/dev/null
ls -la $OUT
