"""On-policy RL core (rsl_rl layout): rollout storage with GAE, the PPO update, the runner."""
