# PPO on StackBlocks (lift 1 -> stack 2 -> stack 3): lerobot-grasp-train --config_path=configs/stack_blocks_ppo.yaml
# Intermediate-stage resets and an auxiliary behaviour-cloning term against the scripted
# stack_expert (queried on the learner's own states, DAgger-style) make the later levels
# learnable in minutes; see docs/STACK_BLOCKS.md.
env:
  type: stack_blocks
  action_mode: ee_delta_pos_yaw
  intermediate_starts: true
num_envs: 2048
max_iterations: 5000
seed: 1
curriculum:
  success_threshold: 0.7
  min_episodes: 256
  replay_fraction: 0.2
expert: stack_expert
bc_coef: 1.0
bc_decay_iterations: 0
policy:
  init_noise_std: 0.3
  actor_hidden_dims: [512, 256, 128]
  critic_hidden_dims: [512, 256, 128]
  num_learning_epochs: 5
  num_mini_batches: 8  # 40 gradient steps per iteration: the BC term gains from more (cheap on a GPU)
  learning_rate: 0.0003
  schedule: fixed  # the adaptive-KL rule shrinks the lr to 1e-5 against the BC term
  gamma: 0.99
  lam: 0.95
  clip_param: 0.2
  value_loss_coef: 1.0
  entropy_coef: 0.005
  num_steps_per_env: 24
  reward_scale: 0.02
