# PPO on GraspCube: lerobot-grasp-train --config_path=configs/grasp_cube_ppo.yaml
env:
  type: grasp_cube
  action_mode: ee_delta_pos_yaw
num_envs: 2048
max_iterations: 5000
seed: 1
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
