#!/usr/bin/env bash
# The main job with embedded defaults: set up, then evaluate the scripted expert on GraspCube
# (curriculum level 3) through lerobot-eval, with rendered videos, into outputs/main/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/bootstrap.sh
export MUJOCO_GL="${MUJOCO_GL:-egl}"
OUT=outputs/main
rm -rf "$OUT/expert_eval"
.venv/bin/lerobot-eval --env.type=grasp_cube --env.curriculum_level=3 --policy.type=grasp_expert \
  --eval.n_episodes=20 --eval.batch_size=10 --output_dir="$OUT/expert_eval"
.venv/bin/python - "$OUT/expert_eval" <<'PY'
import json, sys, pathlib
out = pathlib.Path(sys.argv[1])
info = json.loads((out / "eval_info.json").read_text())["overall"]
print(f"\nscripted expert, GraspCube level 3: {info['pc_success']:.0f}% success over {info['n_episodes']} episodes")
print(f"videos: {out / 'videos'}")
PY
