# PPO on GraspCube for a CPU-only machine (2 cores).
# lerobot-grasp-train --config_path=configs/grasp_cube_ppo_cpu.yaml
# 256 envs and promotion at 50% training success reach 95% at level 3 sooner than 512 envs at the
# spec's 70% (docs/BENCHMARKS.md, "Speed levers"); the in-training evaluation (which picks
# checkpoints/best and stops at --target_success) runs 200 held-out episodes.
env:
  type: grasp_cube
  action_mode: ee_delta_pos_yaw
num_envs: 256
max_iterations: 10000
seed: 1
eval_episodes: 200
curriculum:
  success_threshold: 0.5
policy:
  num_learning_epochs: 5
  num_mini_batches: 4
  learning_rate: 0.0003
  gamma: 0.99
  lam: 0.95
  clip_param: 0.2
  value_loss_coef: 1.0
  entropy_coef: 0.01
  num_steps_per_env: 24
