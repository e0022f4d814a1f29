"""Rollout storage for PPO: ``T x N`` transitions and GAE with time-out bootstrapping."""

from __future__ import annotations

import torch
from torch import Tensor


def compute_gae(rewards: Tensor, values: Tensor, dones: Tensor, last_value: Tensor, gamma: float, lam: float):
    """Generalised advantage estimation over ``(T, N)`` tensors.

    ``rewards`` must already include the time-out bootstrap (``+ gamma * V(s_final)`` on truncated
    steps), so ``dones`` marks every episode end, termination or truncation alike.
    Returns ``(advantages, returns)``.
    """
    T = rewards.shape[0]
    adv = torch.zeros_like(rewards)
    last = torch.zeros_like(last_value)
    for t in reversed(range(T)):
        next_value = last_value if t == T - 1 else values[t + 1]
        not_done = 1.0 - dones[t]
        delta = rewards[t] + gamma * next_value * not_done - values[t]
        last = delta + gamma * lam * not_done * last
        adv[t] = last
    return adv, adv + values


class RolloutStorage:
    def __init__(self, num_steps: int, num_envs: int, obs_dim: int, action_dim: int, device,
                 expert_actions: bool = False) -> None:
        self.T, self.N = num_steps, num_envs
        z = lambda *shape: torch.zeros(*shape, device=device)  # noqa: E731
        self.obs = z(num_steps, num_envs, obs_dim)
        self.actions = z(num_steps, num_envs, action_dim)
        self.log_probs = z(num_steps, num_envs)
        self.values = z(num_steps, num_envs)
        self.rewards = z(num_steps, num_envs)
        self.dones = z(num_steps, num_envs)
        self.mu = z(num_steps, num_envs, action_dim)
        self.sigma = z(num_steps, num_envs, action_dim)
        self.advantages = z(num_steps, num_envs)
        self.returns = z(num_steps, num_envs)
        #: Actions of a scripted expert on the same observations (auxiliary BC), if enabled.
        self.expert_actions = z(num_steps, num_envs, action_dim) if expert_actions else None
        self.step = 0

    def add(self, obs, actions, log_probs, values, rewards, dones, mu, sigma, expert_actions=None) -> None:
        t = self.step
        self.obs[t], self.actions[t], self.log_probs[t], self.values[t] = obs, actions, log_probs, values
        self.rewards[t], self.dones[t], self.mu[t], self.sigma[t] = rewards, dones, mu, sigma
        if self.expert_actions is not None:
            self.expert_actions[t] = expert_actions
        self.step += 1

    def finish(self, last_value: Tensor, gamma: float, lam: float) -> None:
        self.advantages, self.returns = compute_gae(self.rewards, self.values, self.dones, last_value, gamma, lam)
        self.step = 0

    def minibatches(self, num_mini_batches: int, generator: torch.Generator):
        """Shuffled minibatches of flattened transitions (one epoch)."""
        n = self.T * self.N
        flat = {
            "obs": self.obs.reshape(n, -1), "actions": self.actions.reshape(n, -1),
            "log_probs": self.log_probs.reshape(n), "values": self.values.reshape(n),
            "advantages": self.advantages.reshape(n), "returns": self.returns.reshape(n),
            "mu": self.mu.reshape(n, -1), "sigma": self.sigma.reshape(n, -1),
        }
        if self.expert_actions is not None:
            flat["expert_actions"] = self.expert_actions.reshape(n, -1)
        perm = torch.randperm(n, generator=generator).to(self.obs.device)
        size = n // num_mini_batches
        for k in range(num_mini_batches):
            idx = perm[k * size : (k + 1) * size]
            yield {key: v[idx] for key, v in flat.items()}
