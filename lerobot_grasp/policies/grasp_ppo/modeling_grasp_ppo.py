"""Gaussian actor-critic for PPO, behind LeRobot's policy interface.

* ``select_action`` -> mean action (deterministic) or a sample (``config.stochastic`` /
  ``stochastic=True``), ``(B, action_dim)``.
* ``forward`` -> behaviour-cloning loss (Gaussian negative log-likelihood of dataset actions), so
  ``lerobot-train`` can pretrain or fine-tune the actor from demonstrations.
* The running observation normaliser lives inside the model: its statistics are saved with the
  weights (safetensors) and exported with the actor.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE
from torch import Tensor, nn

from lerobot_grasp.policies.grasp_ppo.configuration_grasp_ppo import GraspPPOConfig

_ACT = {"elu": nn.ELU, "relu": nn.ReLU, "tanh": nn.Tanh, "silu": nn.SiLU}

#: LeRobot observation feature -> the env's observation key (``ManipulationVectorEnv``'s obs dict).
ENV_OBS_KEYS = {OBS_STATE: "agent_pos", OBS_ENV_STATE: "environment_state"}


def flatten_obs(obs: Mapping[str, Tensor], keys: Sequence[str]) -> Tensor:
    """The actor-critic's input: the vector observations ``keys`` of ``obs``, float32, concatenated
    in that order (``GraspPPOConfig.observation_keys``: ``observation.state`` then
    ``observation.environment_state``).  The one flattening of the PPO runner, the policy and the
    exported actor (tensor-only, so it traces)."""
    return torch.cat([obs[k].float() for k in keys], dim=-1)


def split_obs(flat, dims: Sequence[int]) -> list:
    """Inverse of :func:`flatten_obs` on the last axis (tensor or array): one part per key of size ``dims``."""
    bounds = [sum(dims[:i]) for i in range(len(dims) + 1)]
    return [flat[..., a:b] for a, b in zip(bounds[:-1], bounds[1:])]


def mlp(in_dim: int, hidden: list[int], out_dim: int, activation: str) -> nn.Sequential:
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(in_dim, h), _ACT[activation]()]
        in_dim = h
    layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


class RunningNorm(nn.Module):
    """Running mean / variance (Chan et al. parallel update), applied as ``(x - mean) / std``."""

    def __init__(self, dim: int, eps: float = 1e-2, clip: float = 10.0) -> None:
        super().__init__()
        self.eps, self.clip = eps, clip
        self.register_buffer("mean", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("var", torch.ones(dim, dtype=torch.float64))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))

    def forward(self, x: Tensor) -> Tensor:
        std = torch.sqrt(self.var + self.eps**2)
        return torch.clamp((x - self.mean.to(x.dtype)) / std.to(x.dtype), -self.clip, self.clip)

    @torch.no_grad()
    def update(self, x: Tensor, reduce=None) -> None:
        """Fold a batch into the statistics; ``reduce`` sums (count, sum, sum of squares) across ranks."""
        x = x.detach().to(torch.float64).reshape(-1, x.shape[-1])
        stats = torch.cat([x.new_tensor([x.shape[0]]), x.sum(0), (x * x).sum(0)])
        if reduce is not None:
            stats = reduce(stats)
        n, s, ss = stats[0], stats[1 : 1 + x.shape[1]], stats[1 + x.shape[1] :]
        if n == 0:
            return
        b_mean = s / n
        b_var = torch.clamp(ss / n - b_mean**2, min=0.0)
        tot = self.count + n
        delta = b_mean - self.mean
        self.mean += delta * n / tot
        self.var = (self.var * self.count + b_var * n + delta**2 * self.count * n / tot) / tot
        self.count = tot


class ActorCritic(nn.Module):
    def __init__(self, obs_dim: int, action_dim: int, cfg: GraspPPOConfig) -> None:
        super().__init__()
        self.obs_norm = RunningNorm(obs_dim) if cfg.obs_normalization else nn.Identity()
        self.actor = mlp(obs_dim, cfg.actor_hidden_dims, action_dim, cfg.activation)
        self.critic = mlp(obs_dim, cfg.critic_hidden_dims, 1, cfg.activation)
        self.log_std = nn.Parameter(torch.full((action_dim,), math.log(cfg.init_noise_std)))
        # Small final layers: initial actions near zero, values near zero (as rsl_rl/CleanRL).
        nn.init.orthogonal_(self.actor[-1].weight, gain=0.01)
        nn.init.zeros_(self.actor[-1].bias)
        nn.init.orthogonal_(self.critic[-1].weight, gain=1.0)
        nn.init.zeros_(self.critic[-1].bias)

    def normalize(self, obs: Tensor) -> Tensor:
        return self.obs_norm(obs)

    def distribution(self, nobs: Tensor) -> torch.distributions.Normal:
        mean = self.actor(nobs)
        std = torch.exp(self.log_std).expand_as(mean)
        return torch.distributions.Normal(mean, std)

    def value(self, nobs: Tensor) -> Tensor:
        return self.critic(nobs).squeeze(-1)

    def forward(self, obs: Tensor) -> Tensor:
        """Deterministic action from raw observations (the exported actor)."""
        return self.actor(self.normalize(obs))


class GraspPPOPolicy(PreTrainedPolicy):
    config_class = GraspPPOConfig
    name = "grasp_ppo"

    def __init__(self, config: GraspPPOConfig, **kwargs) -> None:
        super().__init__(config)
        config.validate_features()
        self.obs_keys = config.observation_keys
        #: Size of each of ``obs_keys`` (the parts of the flat observation, in order).
        self.obs_dims = [config.input_features[k].shape[0] for k in self.obs_keys]
        self.action_dim = config.action_feature.shape[0]
        self.model = ActorCritic(sum(self.obs_dims), self.action_dim, config)

    def get_optim_params(self) -> dict:
        return self.parameters()

    def reset(self) -> None:
        pass

    def flat_obs(self, batch: dict[str, Tensor]) -> Tensor:
        missing = [k for k in self.obs_keys if k not in batch]
        if missing:
            raise KeyError(f"grasp_ppo: batch lacks observation(s) {missing}; it needs {self.obs_keys}")
        obs = flatten_obs(batch, self.obs_keys)
        if not torch.isfinite(obs).all():
            raise ValueError("grasp_ppo: observation contains NaN or inf")
        return obs

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        """Behaviour cloning: negative log-likelihood of the dataset actions under the actor."""
        obs = self.flat_obs(batch)
        if self.training and isinstance(self.model.obs_norm, RunningNorm):
            # The demos' statistics, as PPO's rollouts would fold in: a PPO fine-tune then starts from
            # the normaliser the cloned actor was trained with.
            self.model.obs_norm.update(obs)
        target = batch[ACTION].float()
        if target.ndim == 3:  # (B, 1, A) chunks of length 1
            target = target[:, 0]
        dist = self.model.distribution(self.model.normalize(obs))
        nll = -dist.log_prob(target).sum(-1).mean()
        mse = torch.mean((dist.mean - target) ** 2)
        return nll, {"bc_nll": nll.item(), "bc_mse": mse.item()}

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        return self.select_action(batch, **kwargs)[:, None]

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], stochastic: bool | None = None, **kwargs) -> Tensor:
        obs = self.flat_obs(batch)
        dist = self.model.distribution(self.model.normalize(obs))
        sample = self.config.stochastic if stochastic is None else stochastic
        action = dist.sample() if sample else dist.mean
        return torch.clamp(action, -1.0, 1.0)
