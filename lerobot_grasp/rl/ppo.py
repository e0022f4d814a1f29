"""PPO, rsl_rl-shaped: ``act`` -> ``process_env_step`` (per env step), ``compute_returns``, ``update``.

The algorithm owns the rollout storage, the optimiser and every loss knob: the PPO ones come from
the policy config (``GraspPPOConfig``, saved in ``config.json``), the auxiliary behaviour-cloning
weight and its decay (``bc_coef``, ``bc_decay_iterations``) from the trainer's command line.

The update is written to be read top to bottom, CleanRL-style; the rsl_rl details are the same:
exact Gaussian KL between the rollout and current policies drives the learning rate (x/÷ 1.5
around ``desired_kl``), advantages are normalised per minibatch, gradients are clipped by norm and,
when distributed, averaged across ranks (the KL and the observation statistics too) so every rank
takes the same step.
"""

from __future__ import annotations

import numpy as np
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


def all_reduce_sum(t: Tensor) -> Tensor:
    if _distributed():
        dist.all_reduce(t, op=dist.ReduceOp.SUM)
    return t


def _all_reduce_mean(t: Tensor) -> Tensor:
    if _distributed():
        dist.all_reduce(t, op=dist.ReduceOp.SUM)
        t /= dist.get_world_size()
    return t


class PPO:
    """``generator`` draws the action noise and the minibatch order (the runner's, saved with
    its checkpoints); ``bc_coef > 0`` adds ``bc_coef * |mean action - expert action|^2`` to the
    loss (the expert's actions on the rollout's own states, DAgger-style; stored only when
    ``init_storage(expert_actions=True)``), decayed linearly to 0 over ``bc_decay_iterations``
    (0: constant)."""

    def __init__(self, model: ActorCritic, cfg: GraspPPOConfig, device, generator: torch.Generator | None = None,
                 bc_coef: float = 0.0, bc_decay_iterations: int = 0) -> None:
        self.model, self.cfg, self.device = model, cfg, device
        self.generator = generator if generator is not None else torch.Generator()
        self.bc_coef, self.bc_decay_iterations = float(bc_coef), int(bc_decay_iterations)
        self.learning_rate = cfg.learning_rate
        self.optimizer = torch.optim.Adam(model.parameters(), lr=self.learning_rate)
        self.storage: RolloutStorage | None = None
        self.transition: dict = {}

    def init_storage(self, num_envs: int, obs_dim: int, action_dim: int, expert_actions: bool = False) -> None:
        self.storage = RolloutStorage(self.cfg.num_steps_per_env, num_envs, obs_dim, action_dim, self.device,
                                      expert_actions=expert_actions)

    def bc_weight(self, iteration: int) -> float:
        """Weight of the auxiliary BC term at ``iteration`` (0 without expert actions)."""
        if self.storage is None or self.storage.expert_actions is None:
            return 0.0
        coef, decay = self.bc_coef, self.bc_decay_iterations
        if decay > 0:
            coef *= max(0.0, 1.0 - iteration / decay)
        return coef

    # ------------------------------------------------------------------ rollout
    @torch.inference_mode()
    def act(self, obs: Tensor, expert_actions: Tensor | None = None) -> Tensor:
        """Sampled actions for flat observations ``obs`` (unclipped); folds ``obs`` into the
        observation statistics first and keeps what the storage needs for ``process_env_step``."""
        model = self.model
        if self.cfg.obs_normalization:
            model.obs_norm.update(obs, reduce=all_reduce_sum if _distributed() else None)
        nobs = model.normalize(obs)
        pi = model.distribution(nobs)
        noise = torch.randn(pi.mean.shape, generator=self.generator).to(self.device)
        actions = pi.mean + pi.stddev * noise
        log_prob = pi.log_prob(actions).sum(-1)
        value = model.value(nobs)
        self.transition = {"obs": obs, "actions": actions, "log_probs": log_prob, "values": value,
                           "mu": pi.mean, "sigma": pi.stddev, "expert_actions": expert_actions}
        return actions

    @torch.inference_mode()
    def process_env_step(self, rewards: np.ndarray, terminated: np.ndarray, truncated: np.ndarray,
                         final_obs: Tensor | None = None) -> None:
        """Store the step ``act`` started: rewards times ``reward_scale``; on time-outs
        (``truncated & ~terminated``) the reward gets ``+ gamma * V(final_obs)`` (``final_obs``:
        the flat last observations of the episodes that ended, needed when any is truncated),
        so time limits are not terminal states."""
        cfg, model = self.cfg, self.model
        r = torch.from_numpy(rewards * cfg.reward_scale).to(self.device, torch.float32)
        done = terminated | truncated
        if truncated.any():  # time-out bootstrapping: the episode did not really end
            v_final = model.value(model.normalize(final_obs))
            r = r + cfg.gamma * v_final * torch.from_numpy(truncated & ~terminated).to(self.device, torch.float32)
        t = self.transition
        self.storage.add(t["obs"], t["actions"], t["log_probs"], t["values"], r,
                         torch.from_numpy(done).to(self.device, torch.float32), t["mu"], t["sigma"],
                         expert_actions=t["expert_actions"])
        self.transition = {}

    @torch.inference_mode()
    def compute_returns(self, last_obs: Tensor) -> None:
        """GAE over the full storage, bootstrapped from the value of ``last_obs``."""
        last_value = self.model.value(self.model.normalize(last_obs))
        self.storage.finish(last_value, self.cfg.gamma, self.cfg.lam)

    # ------------------------------------------------------------------ update
    def update(self, iteration: int = 0) -> dict[str, float]:
        """One PPO update on the storage (``iteration`` sets the BC weight's decay)."""
        cfg, storage, bc_coef = self.cfg, self.storage, self.bc_weight(iteration)
        stats = {"value_loss": 0.0, "surrogate_loss": 0.0, "entropy": 0.0, "kl": 0.0, "bounds_loss": 0.0}
        if bc_coef > 0:
            stats["bc_loss"] = 0.0
        n_updates = 0
        for _ in range(cfg.num_learning_epochs):
            for mb in storage.minibatches(cfg.num_mini_batches, self.generator):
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

    def state_dict(self) -> tuple[dict[str, Tensor], dict]:
        """The optimiser as flat tensors (``<param id>.<name>``, for safetensors) and its JSON part
        (learning rate, param groups): what a resumed run needs to continue bit-for-bit."""
        opt = self.optimizer.state_dict()
        tensors = {}
        for pid, st in opt["state"].items():
            for k, v in st.items():
                tensors[f"{pid}.{k}"] = v if torch.is_tensor(v) else torch.tensor(v)
        return tensors, {"learning_rate": self.learning_rate, "param_groups": opt["param_groups"]}

    def load_state_dict(self, tensors: dict[str, Tensor], meta: dict) -> None:
        self.learning_rate = meta["learning_rate"]
        state: dict = {}
        for key, v in tensors.items():
            pid, name = key.split(".", 1)
            state.setdefault(int(pid), {})[name] = v.to(self.device) if name != "step" else v
        self.optimizer.load_state_dict({"state": state, "param_groups": meta["param_groups"]})
        for g in self.optimizer.param_groups:
            g["lr"] = self.learning_rate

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
