"""The PPO update (clipped surrogate, clipped value loss, entropy bonus, adaptive KL lr).

Written to be read top to bottom, CleanRL-style; the rsl_rl details are the same: exact Gaussian
KL between the rollout and current policies drives the learning rate (x/÷ 1.5 around
``desired_kl``), advantages are normalised per minibatch, gradients are clipped by norm and, when
distributed, averaged across ranks (the KL too) so every rank takes the same step.
"""

from __future__ import annotations

import torch
import torch.distributed as dist
from torch import Tensor

from lerobot_grasp.policies.grasp_ppo.configuration_grasp_ppo import GraspPPOConfig
from lerobot_grasp.policies.grasp_ppo.modeling_grasp_ppo import ActorCritic
from lerobot_grasp.rl.storage import RolloutStorage


class TrainingDiverged(FloatingPointError):
    """A NaN/inf appeared in the losses, the parameters or the action std."""


def gaussian_kl(mu_old: Tensor, sigma_old: Tensor, mu: Tensor, sigma: Tensor) -> Tensor:
    """KL(old || new) of diagonal Gaussians, summed over action dims, per sample."""
    return torch.sum(
        torch.log(sigma / sigma_old) + (sigma_old**2 + (mu_old - mu) ** 2) / (2.0 * sigma**2) - 0.5, dim=-1
    )


def surrogate_loss(log_prob: Tensor, old_log_prob: Tensor, adv: Tensor, clip: float) -> Tensor:
    ratio = torch.exp(log_prob - old_log_prob)
    return torch.max(-adv * ratio, -adv * torch.clamp(ratio, 1.0 - clip, 1.0 + clip)).mean()


def value_loss(value: Tensor, old_value: Tensor, returns: Tensor, clip: float, clipped: bool) -> Tensor:
    if not clipped:
        return (returns - value).pow(2).mean()
    value_clipped = old_value + (value - old_value).clamp(-clip, clip)
    return torch.max((value - returns).pow(2), (value_clipped - returns).pow(2)).mean()


def _distributed() -> bool:
    return dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1


def _all_reduce_mean(t: Tensor) -> Tensor:
    if _distributed():
        dist.all_reduce(t, op=dist.ReduceOp.SUM)
        t /= dist.get_world_size()
    return t


class PPO:
    def __init__(self, model: ActorCritic, cfg: GraspPPOConfig, device) -> None:
        self.model, self.cfg, self.device = model, cfg, device
        self.learning_rate = cfg.learning_rate
        self.optimizer = torch.optim.Adam(model.parameters(), lr=self.learning_rate)

    def update(self, storage: RolloutStorage, generator: torch.Generator, bc_coef: float = 0.0) -> dict[str, float]:
        """One PPO update; ``bc_coef > 0`` adds ``bc_coef * |mean action - expert action|^2``
        (the expert's actions on the rollout's own states, DAgger-style; see the trainer's
        ``expert`` option)."""
        cfg = self.cfg
        stats = {"value_loss": 0.0, "surrogate_loss": 0.0, "entropy": 0.0, "kl": 0.0, "bounds_loss": 0.0}
        if bc_coef > 0:
            stats["bc_loss"] = 0.0
        n_updates = 0
        for _ in range(cfg.num_learning_epochs):
            for mb in storage.minibatches(cfg.num_mini_batches, generator):
                nobs = self.model.normalize(mb["obs"])
                pi = self.model.distribution(nobs)
                log_prob = pi.log_prob(mb["actions"]).sum(-1)
                entropy = pi.entropy().sum(-1).mean()
                value = self.model.value(nobs)

                # Adaptive learning rate from the KL between rollout and current policy.
                with torch.no_grad():
                    kl = gaussian_kl(mb["mu"], mb["sigma"], pi.mean, pi.stddev).mean()
                    kl = _all_reduce_mean(kl.clone())
                if cfg.schedule == "adaptive":
                    if kl > 2.0 * cfg.desired_kl:
                        self.learning_rate = max(1e-5, self.learning_rate / 1.5)
                    elif 0.0 < kl < 0.5 * cfg.desired_kl:
                        self.learning_rate = min(1e-2, self.learning_rate * 1.5)
                    for group in self.optimizer.param_groups:
                        group["lr"] = self.learning_rate

                adv = mb["advantages"]
                adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                pg_loss = surrogate_loss(log_prob, mb["log_probs"], adv, cfg.clip_param)
                v_loss = value_loss(value, mb["values"], mb["returns"], cfg.clip_param, cfg.use_clipped_value_loss)
                # Keep the action mean inside the action box: the env clips to [-1, 1], so a mean
                # that drifts beyond it (e.g. pushing down into the table, which costs nothing)
                # stops exploring the other direction (rl_games' bounds loss).
                bounds = torch.relu(pi.mean.abs() - 1.0).pow(2).sum(-1).mean()
                loss = pg_loss + cfg.value_loss_coef * v_loss - cfg.entropy_coef * entropy + cfg.bounds_loss_coef * bounds
                if bc_coef > 0:
                    bc = (pi.mean - mb["expert_actions"]).pow(2).sum(-1).mean()
                    loss = loss + bc_coef * bc
                    stats["bc_loss"] += bc.item()
                if not torch.isfinite(loss):
                    raise TrainingDiverged(
                        f"PPO loss is not finite (surrogate {pg_loss.item()}, value {v_loss.item()}, "
                        f"entropy {entropy.item()}); lower policy.learning_rate or check the rewards"
                    )

                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                if _distributed():
                    for p in self.model.parameters():
                        if p.grad is not None:
                            _all_reduce_mean(p.grad)
                torch.nn.utils.clip_grad_norm_(self.model.parameters(), cfg.max_grad_norm)
                self.optimizer.step()

                stats["value_loss"] += v_loss.item()
                stats["surrogate_loss"] += pg_loss.item()
                stats["entropy"] += entropy.item()
                stats["kl"] += kl.item()
                stats["bounds_loss"] += bounds.item()
                n_updates += 1
        self.check_finite()
        stats = {k: v / n_updates for k, v in stats.items()}
        stats["learning_rate"] = self.learning_rate
        stats["action_std"] = float(torch.exp(self.model.log_std.detach()).mean())
        return stats

    def check_finite(self) -> None:
        for name, p in self.model.named_parameters():
            if not torch.isfinite(p).all():
                raise TrainingDiverged(f"parameter {name} became NaN/inf; lower policy.learning_rate")
        std = torch.exp(self.model.log_std)
        if not (torch.isfinite(std).all() and (std > 0).all()):
            raise TrainingDiverged(f"action std is invalid ({std.tolist()}); lower policy.learning_rate")


def explained_variance(values: Tensor, returns: Tensor) -> float:
    var = returns.var()
    return float("nan") if var == 0 else float(1 - (returns - values).var() / var)
