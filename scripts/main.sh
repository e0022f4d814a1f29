#!/usr/bin/env bash
# The main job with embedded defaults (CPU only), into outputs/main/:
#   1. the scripted expert on GraspCube level 3 through lerobot-eval, with rendered videos;
#   2. PPO from scratch with configs/grasp_cube_ppo_cpu.yaml (256 envs) until its in-training evaluation
#      (200 held-out episodes at curriculum level 3) reaches 98% success (so the checkpoint kept, checkpoints/best,
#      holds >= 95% on fresh episodes), or MAIN_TRAIN_MAX_MINUTES (default 30);
#   3. the trained policy evaluated per curriculum level with lerobot-grasp-eval (report + plot);
#   4. a few episodes of it recorded as a LeRobotDataset (both cameras) and one replayed to a Rerun .rrd.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/bootstrap.sh
export MUJOCO_GL="${MUJOCO_GL:-egl}"
OUT=outputs/main
MINUTES="${MAIN_TRAIN_MAX_MINUTES:-30}"
TARGET="${MAIN_TRAIN_TARGET:-0.98}"
rm -rf "$OUT"
mkdir -p "$OUT"

echo "== 1/4 scripted expert through lerobot-eval (level 3, 20 episodes, videos)"
.venv/bin/lerobot-eval --env.type=grasp_cube --env.curriculum_level=3 --policy.type=grasp_expert \
  --eval.n_episodes=20 --eval.batch_size=10 --output_dir="$OUT/expert_eval" 2>&1 | tail -n 3

echo "== 2/4 PPO from scratch until ${TARGET} success at level 3 (cap ${MINUTES} min) on this machine's CPUs"
.venv/bin/lerobot-grasp-train --config_path=configs/grasp_cube_ppo_cpu.yaml \
  --target_success="$TARGET" --max_minutes="$MINUTES" --output_dir="$OUT/ppo"

# The best evaluated checkpoint (a policy can degrade after its best evaluation); last if none was evaluated.
CKPT="$OUT/ppo/checkpoints/best"
[ -e "$CKPT" ] || CKPT="$OUT/ppo/checkpoints/last"
echo "== 3/4 evaluation of the trained policy (checkpoint $(basename "$(readlink -f "$CKPT")")) per curriculum level"
.venv/bin/lerobot-grasp-eval --policy.path="$CKPT/pretrained_model" \
  --env.type=grasp_cube --env.action_mode=ee_delta_pos_yaw --suite=levels --n_episodes=50 \
  --output_dir="$OUT/ppo_eval" > /dev/null

echo "== 4/4 rollouts as a LeRobot dataset + Rerun replay"
.venv/bin/lerobot-grasp-record --policy.path="$CKPT/pretrained_model" --env.type=grasp_cube \
  --env.action_mode=ee_delta_pos_yaw --env.obs_type=pixels_state --env.image_size=64 --env.curriculum_level=1 \
  --num_episodes=4 --num_envs=4 --dataset.repo_id=local/grasp_cube_ppo_rollouts --dataset.root="$OUT/dataset" \
  --progress_bar=false
.venv/bin/lerobot-grasp-replay --dataset.repo_id=local/grasp_cube_ppo_rollouts --dataset.root="$OUT/dataset" \
  --episode_index=0 --output="$OUT/replay_episode0.rrd"

.venv/bin/python - "$OUT" <<'PY'
import json, sys, pathlib
out = pathlib.Path(sys.argv[1])
expert = json.loads((out / "expert_eval" / "eval_info.json").read_text())["overall"]
print(f"\nscripted expert, level 3: {expert['pc_success']:.0f}% success over {expert['n_episodes']} episodes;"
      f" videos in {out / 'expert_eval' / 'videos'}")
summary = json.loads((out / "ppo" / "train_summary.json").read_text())
hit = summary.get("reached_target_at")
when = (f"reached the target at {hit['wall_s'] / 60:.1f} min ({hit['env_steps'] / 1e6:.1f}M env steps)" if hit
        else f"did NOT reach the target within the cap (best in-training evaluation {summary.get('best_eval_success')})")
print(f"PPO: {when}; {summary['iterations']} iterations, {summary['env_steps'] / 1e6:.1f}M env steps, "
      f"curriculum level {summary['final_curriculum_level']}; learning curve {out / 'ppo' / 'learning_curve.png'}")
for row in json.loads((out / "ppo_eval" / "eval_info.json").read_text())["suites"]["levels"]:
    print(f"  {row['condition']}: success {row['success_rate'] * 100:.0f}%  grasp {row['grasp_rate'] * 100:.0f}%"
          f"  lift {row['lift_rate'] * 100:.0f}%")
print(f"report: {out / 'ppo_eval' / 'report.md'}")
print(f"dataset: {out / 'dataset'} (LeRobotDataset v3; card {out / 'dataset' / 'README.md'}); "
      f"replay: rerun {out / 'replay_episode0.rrd'}")
PY
