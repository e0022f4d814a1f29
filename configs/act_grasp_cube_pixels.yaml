# LeRobot's ACT from the cameras + proprioception only (what a real arm has: no cube pose).
# The demos carry observation.environment_state (the expert's privileged input); input_features
# leave it out, so the policy never reads it and lerobot-eval builds the env with
# --env.obs_type=pixels (cameras + proprioception only):
#   lerobot-train --config_path=configs/act_grasp_cube_pixels.yaml --output_dir=outputs/act_grasp_cube_pixels
#   lerobot-eval --policy.path=outputs/act_grasp_cube_pixels/checkpoints/last/pretrained_model --env.type=grasp_cube
dataset:
  repo_id: lerobot-grasp/grasp_cube_expert_cams
  root: datasets/grasp_cube_expert_cams
  video_backend: pyav
env:
  type: grasp_cube
  obs_type: pixels         # cameras + proprioception, no observation.environment_state
  image_size: 96           # = the dataset's video size
  curriculum_level: 1      # = the level the demos were recorded at
  action_mode: joint_pos   # = the expert's actions
  render_height: 240
  render_width: 320
policy:
  type: act
  input_features:          # everything but observation.environment_state
    observation.state: {type: STATE, shape: [29]}
    observation.images.front: {type: VISUAL, shape: [3, 96, 96]}
    observation.images.wrist: {type: VISUAL, shape: [3, 96, 96]}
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
