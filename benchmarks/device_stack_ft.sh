#!/usr/bin/env bash
# Fine-tune the shipped StackBlocks policy (policies/stack_blocks_ppo) on the current arm dynamics,
# on the GPU machine (16 cores + 1 GPU), in one call; carry .whl (wheels: .whl/core always,
# .whl/fb only where the image lacks the module).
#
# Usage: OUT=... bash benchmarks/device_stack_ft.sh [minutes=6.5] [extra lerobot-grasp-train flags]
# $OUT gets: policy_best.tgz / policy_last.tgz (pretrained_model of checkpoints/best and /last),
# train_summary.json, learning_curve.png, trainer_state.json, train.log, expert_eval_info.json
# (lerobot-grasp-eval of the scripted stack_expert, 50 episodes per level, run beside the training).
set -uo pipefail
MIN=${1:-6.5}; shift || true
export PYTHONUNBUFFERED=1
unset MUJOCO_GL
python3 -c "import torch, numpy; print('torch', torch.__version__, 'numpy', numpy.__version__, 'cuda', torch.cuda.is_available())" || exit 2
nvidia-smi -L
python3 -m pip list 2>/dev/null | grep -i -E "^(matplotlib|huggingface.hub|safetensors|protobuf|tensorboard|opencv|pillow|pyyaml|tqdm|fsspec|httpx|hf.xet|packaging|torchvision) " | tr '\n' ';'; echo
SITE=${SITE:-/tmp/site}
pipi() { local o rc; o=$(python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target $SITE "$@" 2>&1); rc=$?
  echo "$o" | grep -v -i -E "warn|target directory|^$"; return $rc; }
pipi .whl/core/*.whl || { echo "core install failed: one wheel at a time"; for w in .whl/core/*.whl; do pipi $w; done; }
export PYTHONPATH=$SITE:$PWD
fb() { ls .whl/fb/$1-*.whl; }
python3 -c "import matplotlib.pyplot" 2>/dev/null || { echo "fallback: matplotlib"; pipi $(for n in matplotlib cycler fonttools kiwisolver pyparsing contourpy python_dateutil six; do fb $n; done); }
python3 -c "import huggingface_hub as h, sys; sys.exit(int(h.__version__.split('.')[0]) < 1)" 2>/dev/null || { echo "fallback: huggingface_hub"; pipi $(for n in huggingface_hub hf_xet httpx httpcore h11 anyio click; do fb $n; done); }
python3 -c "import safetensors" 2>/dev/null || { echo "fallback: safetensors"; pipi $(fb safetensors); }
python3 -c "from torch.utils.tensorboard import SummaryWriter" 2>/dev/null || { echo "fallback: protobuf"; pipi $(fb protobuf); }
CHECK="import lerobot_grasp.scripts.train, lerobot_grasp.rl.runner, lerobot_grasp.rl.plots, lerobot_grasp.policies.grasp_ppo.modeling_grasp_ppo, lerobot_grasp.policies.grasp_ppo.processor_grasp_ppo, matplotlib.pyplot, mujoco; from torch.utils.tensorboard import SummaryWriter; print('imports ok, mujoco', mujoco.__version__)"
python3 -c "$CHECK" 2>&1 | tail -4 || { echo "import check failed: installing every fallback wheel"; pipi .whl/fb/*.whl
  python3 -c "$CHECK" 2>&1 | tail -6 || { echo "imports still fail: stopping"; exit 3; }; }
# Diagnostic beside the training, at the lowest priority: does the scripted expert (the BC teacher) stack on this arm?
(nice -n 19 timeout 420 python3 -m lerobot_grasp.scripts.eval --env.type=stack_blocks --policy.type=stack_expert \
  --suite=levels --n_episodes=50 --num_threads=2 --output_dir=/tmp/expert_eval > /tmp/expert_eval.log 2>&1; \
  cp /tmp/expert_eval/eval_info.json $OUT/expert_eval_info.json 2>/dev/null) &
RUN=/tmp/stack_ft; rm -rf $RUN
timeout -s INT ${TRAIN_TIMEOUT:-530} python3 -m lerobot_grasp.scripts.train --config_path=configs/stack_blocks_ppo.yaml \
  --policy.path=policies/stack_blocks_ppo --policy.device=${DEVICE:-cuda} --policy.num_mini_batches=8 --curriculum.start_level=2 \
  --seed=1 --max_minutes=$MIN --eval_freq=25 --target_success=0.9 --progress_bar=false --output_dir=$RUN "$@" 2>&1 \
  | grep -v -i warn | tee $OUT/train.log | grep -E "eval|stopped|Error|error" | tail -40
ls -la $RUN/checkpoints
[ -e $RUN/checkpoints/best ] && tar -chzf $OUT/policy_best.tgz -C $RUN/checkpoints/best pretrained_model
[ -e $RUN/checkpoints/last ] && tar -chzf $OUT/policy_last.tgz -C $RUN/checkpoints/last pretrained_model
cp $RUN/train_summary.json $RUN/learning_curve.png $OUT/ 2>/dev/null
cp $RUN/checkpoints/last/training_state/trainer_state.json $OUT/ 2>/dev/null
cat $RUN/train_summary.json 2>/dev/null
grep -v -i warn /tmp/expert_eval.log | tail -8
ls -la $OUT
