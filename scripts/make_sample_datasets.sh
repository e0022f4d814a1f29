#!/usr/bin/env bash
# Regenerates the sample datasets shipped in datasets/ (scripted-expert demonstrations).
#   bash scripts/make_sample_datasets.sh            # all of them
#   bash scripts/make_sample_datasets.sh grasp_cube_expert_state
# Each is recorded to a temporary root by lerobot-grasp-record and moved into datasets/ only once
# complete, replacing the old copy. Add a task by adding one line to the table below.
set -euo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL="${MUJOCO_GL:-egl}"

# name | repo id | recorder arguments
SAMPLES=(
  "grasp_cube_expert_cams|lerobot-grasp/grasp_cube_expert_cams|--env.type=grasp_cube --policy.type=grasp_expert --env.obs_type=pixels_state --env.image_size=96 --env.curriculum_level=1 --num_episodes=12 --num_envs=12 --seed=0"
  "grasp_cube_expert_state|lerobot-grasp/grasp_cube_expert_state|--env.type=grasp_cube --policy.type=grasp_expert --levels=[0,1,2,3] --num_episodes=40 --num_envs=20 --seed=0"
  "stack_blocks_expert_cams|lerobot-grasp/stack_blocks_expert_cams|--env.type=stack_blocks --policy.type=stack_expert --env.obs_type=pixels_state --env.image_size=96 --env.curriculum_level=2 --num_episodes=6 --num_envs=6 --seed=0"
)

tmp="$(mktemp -d outputs/.sample_datasets.XXXX 2>/dev/null || (mkdir -p outputs && mktemp -d outputs/.sample_datasets.XXXX))"
trap 'rm -rf "$tmp"' EXIT
for row in "${SAMPLES[@]}"; do
  IFS='|' read -r name repo args <<<"$row"
  if [ "$#" -gt 0 ] && [[ " $* " != *" $name "* ]]; then continue; fi
  echo "== $name"
  # shellcheck disable=SC2086
  .venv/bin/lerobot-grasp-record $args --dataset.repo_id="$repo" --dataset.root="$tmp/$name" --progress_bar=false
  rm -rf "datasets/$name"
  mkdir -p datasets
  mv "$tmp/$name" "datasets/$name"
  du -sh "datasets/$name"
done
