# Behaviour-cloning warm start of grasp_ppo (the PPO actor) on state-only expert demonstrations:
#   lerobot-train --config_path=configs/grasp_ppo_bc_grasp_cube.yaml --output_dir=outputs/bc
# then fine-tune it with PPO (same action mode as the demos: the expert acts in joint_pos):
#   lerobot-grasp-train --config_path=configs/grasp_cube_ppo.yaml --env.action_mode=joint_pos \
#     --policy.path=outputs/bc/checkpoints/last/pretrained_model
dataset:
  repo_id: lerobot-grasp/grasp_cube_expert_state
  root: datasets/grasp_cube_expert_state
env:
  type: grasp_cube
  obs_type: state
  action_mode: joint_pos
  curriculum_level: 2
  render_height: 240
  render_width: 320
policy:
  type: grasp_ppo
  device: cpu
  push_to_hub: false
  bc_lr: 0.001
steps: 3000
batch_size: 256
num_workers: 2
log_freq: 100
save_freq: 1000
env_eval_freq: 1000
eval:
  n_episodes: 20
  batch_size: 20
  use_async_envs: false
trackio:   # LeRobot 0.7 (was wandb in 0.6): off, no Space needed
  enable: false
