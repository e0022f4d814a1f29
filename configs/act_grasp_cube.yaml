# LeRobot's ACT on the shipped GraspCube expert demonstrations (front + wrist cameras, 96x96),
# evaluated in grasp_cube every env_eval_freq steps:
#   lerobot-train --config_path=configs/act_grasp_cube.yaml --output_dir=outputs/act_grasp_cube
# More demos: record them with lerobot-grasp-record (same env options) and pass
# --dataset.repo_id=... --dataset.root=...  (benchmarks/bench_act_demos.py does this per demo count).
dataset:
  repo_id: lerobot-grasp/grasp_cube_expert_cams
  root: datasets/grasp_cube_expert_cams
  video_backend: pyav
env:
  type: grasp_cube
  obs_type: pixels_state   # the cameras ACT reads (observation.images.front / .wrist)
  image_size: 96           # = the dataset's video size
  curriculum_level: 1      # = the level the demos were recorded at
  action_mode: joint_pos   # = the expert's actions
  render_height: 240
  render_width: 320
policy:
  type: act
  device: null             # auto: cuda if available
  push_to_hub: false
  pretrained_backbone_weights: null   # offline: no torchvision download (set ResNet18_Weights.IMAGENET1K_V1 if online)
  chunk_size: 25           # 1 s of actions at 25 Hz
  n_action_steps: 25
  dim_feedforward: 1024
  n_encoder_layers: 2
steps: 30000
batch_size: 32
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
