# StackBlocks PPO sized for a few CPU cores (short learnability checks): same recipe, fewer envs.
env:
  type: stack_blocks
  action_mode: ee_delta_pos_yaw
  intermediate_starts: true
num_envs: 128
max_iterations: 5000
seed: 1
eval_episodes: 32
curriculum:
  success_threshold: 0.7
  min_episodes: 64
  replay_fraction: 0.2
expert: stack_expert
bc_coef: 1.0
bc_decay_iterations: 0
policy:
  device: cpu
  init_noise_std: 0.3
  actor_hidden_dims: [512, 256, 128]
  critic_hidden_dims: [512, 256, 128]
  num_learning_epochs: 5
  num_mini_batches: 4
  learning_rate: 0.0003
  schedule: fixed  # the adaptive-KL rule shrinks the lr to 1e-5 against the BC term
  gamma: 0.99
  lam: 0.95
  clip_param: 0.2
  value_loss_coef: 1.0
  entropy_coef: 0.005
  num_steps_per_env: 24
  reward_scale: 0.02
