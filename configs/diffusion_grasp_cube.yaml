# LeRobot's Diffusion Policy on the shipped GraspCube expert demonstrations (front + wrist cameras,
# 96x96), evaluated in grasp_cube every env_eval_freq steps:
#   lerobot-train --config_path=configs/diffusion_grasp_cube.yaml --output_dir=outputs/diffusion_grasp_cube
# Needs `diffusers` (lerobot's `diffusion` extra, part of this package's dependencies). Same data and
# env options as configs/act_grasp_cube.yaml; more demos: record them with lerobot-grasp-record.
dataset:
  repo_id: lerobot-grasp/grasp_cube_expert_cams
  root: datasets/grasp_cube_expert_cams
  video_backend: pyav
env:
  type: grasp_cube
  obs_type: pixels_state   # the cameras the policy reads (observation.images.front / .wrist)
  image_size: 96           # = the dataset's video size
  curriculum_level: 1      # = the level the demos were recorded at
  action_mode: joint_pos   # = the expert's actions
  render_height: 240
  render_width: 320
policy:
  type: diffusion
  device: null             # auto: cuda if available
  push_to_hub: false
  pretrained_backbone_weights: null   # offline: ResNet-18 from scratch ...
  use_group_norm: true                # ... with GroupNorm (LeRobot's rule for non-pretrained backbones)
  crop_shape: [84, 84]     # random crops of the 96x96 views in training, centre crop at inference
  n_obs_steps: 2
  horizon: 16              # 0.64 s of actions at 25 Hz
  n_action_steps: 8
  down_dims: [256, 512, 1024]
  num_inference_steps: 10  # DDIM-style fast sampling at eval (100 training timesteps)
  noise_scheduler_type: DDIM
steps: 50000
batch_size: 64
num_workers: 4
log_freq: 200
save_freq: 10000
env_eval_freq: 5000
eval:
  n_episodes: 20
  batch_size: 10           # envs in one batched grasp_cube env (0 would start async workers)
  use_async_envs: false
trackio:   # LeRobot 0.7 (was wandb in 0.6): off, no Space needed
  enable: false
