"""The PPO runner: rollouts on the batched env, updates, curriculum, logging, checkpoints.

Checkpoints follow lerobot-train's layout::

    output_dir/checkpoints/<iteration:06d>/pretrained_model/   config.json, model.safetensors,
                                                              policy_*processor*, train_config.json
    output_dir/checkpoints/<iteration:06d>/training_state/     optimizer, RNGs, curriculum, env state
    output_dir/checkpoints/last -> <iteration:06d>

Rank 0 writes every file (the other ranks send it their env state, so no shared disk is
needed). Each checkpoint is written to a temporary folder and renamed into place, and ``last`` is swapped
atomically, so an interrupted run always leaves a complete checkpoint.  ``--resume=true``
restores everything a future step depends on (weights, optimiser, learning rate, observation
statistics, curriculum, env physics state, RNGs), so a resumed run continues bit-for-bit like an
uninterrupted one (tested).
"""

from __future__ import annotations

import json
import logging
import math
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from safetensors.numpy import load_file as load_np, save as save_np_bytes
from safetensors.torch import load_file as load_pt, save_file as save_pt

from lerobot_grasp.envs.curriculum import SuccessCurriculum
from lerobot_grasp.policies.grasp_ppo.modeling_grasp_ppo import ENV_OBS_KEYS, flatten_obs, split_obs
from lerobot_grasp.rl.ppo import PPO, TrainingDiverged
from lerobot_grasp.rl.storage import RolloutStorage

log = logging.getLogger("lerobot_grasp.train")


# ----------------------------------------------------------------------------- distributed
@dataclass
class DistInfo:
    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def init_distributed(device: str, backend: str | None = None) -> DistInfo:
    """Join the process group torchrun set up (default gloo on CPU, NCCL on GPUs); no-op otherwise."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return DistInfo()
    if not dist.is_initialized():
        dist.init_process_group(backend=backend or ("nccl" if device.startswith("cuda") else "gloo"))
    return DistInfo(dist.get_rank(), dist.get_world_size(), int(os.environ.get("LOCAL_RANK", "0")))


def all_reduce_sum(t: torch.Tensor) -> torch.Tensor:
    if dist.is_initialized() and dist.get_world_size() > 1:
        dist.all_reduce(t, op=dist.ReduceOp.SUM)
    return t


# ----------------------------------------------------------------------------- experts
#: Scripted teachers usable for the auxiliary BC term: stateless (the action depends on the
#: current observation only), so they can be queried on any state the learner visits.
EXPERTS = {
    "stack_expert": ("lerobot_grasp.policies.experts.stack_blocks_expert", "StackBlocksExpert"),
}


def make_expert(name: str):
    if name not in EXPERTS:
        raise ValueError(f"expert must be one of {sorted(EXPERTS)} (stateless scripted experts), got {name!r}")
    import importlib

    module, cls = EXPERTS[name]
    return getattr(importlib.import_module(module), cls)()


# ----------------------------------------------------------------------------- runner
#: First seed of the in-training evaluations (above training's seeds, apart from lerobot-eval's
#: --seed=1000000 sets and lerobot-grasp-eval's 20,000,000).
EVAL_SEED_BASE = 10_000_000


@dataclass
class IterationLog:
    iteration: int
    env_steps: int
    wall_s: float
    curriculum_level: int
    stats: dict = field(default_factory=dict)


class PPORunner:
    def __init__(self, cfg, env, policy, eval_env=None, dist_info: DistInfo | None = None) -> None:
        self.cfg = cfg
        self.env = env
        self.eval_env = eval_env
        self.policy = policy
        self.dist = dist_info or DistInfo()
        self.device = torch.device(policy.config.device)
        self.model = policy.model
        pcfg = policy.config
        self.ppo = PPO(self.model, pcfg, self.device)
        self.num_envs = env.num_envs
        obs_dim = sum(pcfg.input_features[k].shape[0] for k in pcfg.observation_keys)
        #: Scripted teacher for the auxiliary BC term (``cfg.expert``), queried on every state.
        self.expert = make_expert(cfg.expert) if getattr(cfg, "expert", None) else None
        self.storage = RolloutStorage(pcfg.num_steps_per_env, self.num_envs, obs_dim, policy.action_dim, self.device,
                                      expert_actions=self.expert is not None)
        self.curriculum = SuccessCurriculum(cfg.curriculum, len(env.cfg.levels))
        self.np_rng = np.random.default_rng(cfg.seed + 7919 * self.dist.rank)
        self.torch_gen = torch.Generator().manual_seed(cfg.seed + 104729 * self.dist.rank)
        self.iteration = 0
        self.env_steps = 0
        self.wall_s = 0.0
        self.ep_return = np.zeros(self.num_envs)
        self.ep_len = np.zeros(self.num_envs, dtype=np.int64)
        self.history: list[dict] = []
        self.best_eval: float | None = None
        #: Iteration of ``checkpoints/best`` (the best in-training evaluation so far).
        self.best_iteration: int | None = None
        self.reached_target_at: dict | None = None
        self.obs = None

    # ------------------------------------------------------------------ helpers
    def _flat(self, obs: dict) -> torch.Tensor:
        keys = self.policy.obs_keys
        x = flatten_obs({k: torch.from_numpy(obs[ENV_OBS_KEYS[k]]) for k in keys}, keys).to(self.device)
        if not torch.isfinite(x).all():
            raise TrainingDiverged("the environment returned a NaN/inf observation")
        return x

    def expert_actions(self, obs: torch.Tensor) -> torch.Tensor:
        """The scripted expert's actions on flat observations (agent_pos | environment_state)."""
        x = obs.detach().cpu().double().numpy()
        a = self.expert.act(*split_obs(x, self.policy.obs_dims))
        if a.shape != (len(x), self.policy.action_dim):
            raise ValueError(
                f"expert {self.cfg.expert!r} returned actions of shape {a.shape[1:]}, the policy acts in "
                f"({self.policy.action_dim},): use the env/action_mode the expert is written for"
            )
        return torch.as_tensor(a, dtype=torch.float32, device=self.device)

    def bc_coef(self) -> float:
        """Weight of the auxiliary BC term now: ``bc_coef``, decayed linearly to 0 over
        ``bc_decay_iterations`` iterations (0: constant)."""
        if self.expert is None:
            return 0.0
        coef, decay = float(self.cfg.bc_coef), int(self.cfg.bc_decay_iterations)
        if decay > 0:
            coef *= max(0.0, 1.0 - self.iteration / decay)
        return coef

    def _sync_parameters(self) -> None:
        if self.dist.world_size > 1:
            for t in list(self.model.parameters()) + list(self.model.buffers()):
                dist.broadcast(t.data, src=0)

    # ------------------------------------------------------------------ rollout
    @torch.inference_mode()
    def rollout(self) -> dict:
        cfg, pcfg, model = self.cfg, self.policy.config, self.model
        finished = {"success": [], "level": [], "return": [], "length": [], "grasped": [], "lifted": []}
        if self.obs is None:
            self.env.set_curriculum_level(self.curriculum.sample_levels(self.num_envs, self.np_rng))
            obs, _ = self.env.reset(seed=cfg.seed + self.dist.rank * self.num_envs)
            # Randomised initial episode lengths (as rsl_rl): envs finish at different steps, so
            # every iteration sees finished episodes and the batch is not in lock-step.
            self.env.elapsed[:] = self.np_rng.integers(0, self.env._max_episode_steps, size=self.num_envs)
            self.obs = self._flat(obs)
            self.phase_flags = np.zeros((self.num_envs, 2), dtype=bool)
        reduce = all_reduce_sum if self.dist.world_size > 1 else None
        step_reward_sum = 0.0
        for _ in range(pcfg.num_steps_per_env):
            obs = self.obs
            if pcfg.obs_normalization:
                model.obs_norm.update(obs, reduce=reduce)
            nobs = model.normalize(obs)
            pi = model.distribution(nobs)
            noise = torch.randn(pi.mean.shape, generator=self.torch_gen).to(self.device)
            actions = pi.mean + pi.stddev * noise
            log_prob = pi.log_prob(actions).sum(-1)
            value = model.value(nobs)
            expert_actions = self.expert_actions(obs) if self.expert is not None else None
            next_obs, reward, term, trunc, info = self.env.step(actions.clamp(-1.0, 1.0).cpu().numpy())
            reward = np.asarray(reward, dtype=np.float64)
            self.ep_return += reward
            step_reward_sum += float(reward.sum())
            self.ep_len += 1
            self.phase_flags[:, 0] |= info["is_grasped"]
            self.phase_flags[:, 1] |= info["is_lifted"]
            r = torch.from_numpy(reward * pcfg.reward_scale).to(self.device, torch.float32)
            done = term | trunc
            if trunc.any():  # time-out bootstrapping: the episode did not really end
                final = self._flat(info["final_obs"])
                v_final = model.value(model.normalize(final))
                r = r + pcfg.gamma * v_final * torch.from_numpy(trunc & ~term).to(self.device, torch.float32)
            self.storage.add(obs, actions, log_prob, value, r, torch.from_numpy(done).to(self.device, torch.float32),
                             pi.mean, pi.stddev, expert_actions=expert_actions)
            if done.any():
                fi = info["final_info"]
                finished["success"].append(fi["is_success"][done])
                finished["level"].append(fi["curriculum_level"][done])
                finished["return"].append(self.ep_return[done])
                finished["length"].append(self.ep_len[done])
                finished["grasped"].append(self.phase_flags[done, 0])
                finished["lifted"].append(self.phase_flags[done, 1])
                self.ep_return[done] = 0.0
                self.ep_len[done] = 0
                self.phase_flags[done] = False
            self.obs = self._flat(next_obs)
        finished_out = {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in finished.items()}
        finished_out["step_reward"] = step_reward_sum / (pcfg.num_steps_per_env * self.num_envs)
        last_value = model.value(model.normalize(self.obs))
        self.storage.finish(last_value, pcfg.gamma, pcfg.lam)
        self.env_steps += pcfg.num_steps_per_env * self.num_envs * self.dist.world_size
        return finished_out

    # ------------------------------------------------------------------ one iteration
    def iterate(self) -> IterationLog:
        t0 = time.perf_counter()
        fin = self.rollout()
        t1 = time.perf_counter()
        stats = self.ppo.update(self.storage, self.torch_gen, bc_coef=self.bc_coef())
        if self.dist.world_size > 1:
            self.check_ranks_in_sync()
        t2 = time.perf_counter()
        # Curriculum statistics summed over ranks, so every rank takes the same decision.
        level = self.curriculum.level
        at = fin["level"] == level
        counts = torch.tensor([float(at.sum()), float(fin["success"][at].sum())], dtype=torch.float64)
        all_reduce_sum(counts)
        self.curriculum.episodes += int(counts[0])
        self.curriculum.successes += int(counts[1])
        rate_at_level = self.curriculum.success_rate()
        promoted = self.curriculum.update()
        self.env.set_curriculum_level(self.curriculum.sample_levels(self.num_envs, self.np_rng))
        self.iteration += 1
        self.wall_s += t2 - t0
        stats.update(
            rollout_s=t1 - t0, update_s=t2 - t1,
            env_steps_per_s=self.policy.config.num_steps_per_env * self.num_envs / max(t1 - t0, 1e-9),
            episodes=int(len(fin["success"])),
            mean_return=float(fin["return"].mean()) if len(fin["return"]) else float("nan"),
            success_rate=float(fin["success"].mean()) if len(fin["success"]) else float("nan"),
            success_rate_at_level=rate_at_level, promoted=bool(promoted), bc_coef=self.bc_coef(),
            mean_step_reward=fin["step_reward"],
        )
        for lv in range(len(self.env.cfg.levels)):
            sel = fin["level"] == lv
            if sel.any():
                stats[f"success_level{lv}"] = float(fin["success"][sel].mean())
                stats[f"grasp_level{lv}"] = float(fin["grasped"][sel].mean())
                stats[f"lift_level{lv}"] = float(fin["lifted"][sel].mean())
        return IterationLog(self.iteration, self.env_steps, self.wall_s, level, stats)

    def check_ranks_in_sync(self) -> None:
        """Every rank must hold identical parameters and observation statistics after an update."""
        with torch.no_grad():
            flat = torch.cat([t.detach().double().reshape(-1).cpu() for t in
                              list(self.model.parameters()) + list(self.model.buffers())])
            lo, hi = flat.clone(), flat.clone()
            dist.all_reduce(lo, op=dist.ReduceOp.MIN)
            dist.all_reduce(hi, op=dist.ReduceOp.MAX)
        if not torch.equal(lo, hi):
            raise RuntimeError(f"ranks diverged at iteration {self.iteration}: parameters differ across ranks")
        if self.dist.is_main and (self.iteration % 10 == 0 or self.iteration < 1):
            log.info("iteration %d: %d ranks in sync (parameters identical)", self.iteration, self.dist.world_size)

    # ------------------------------------------------------------------ evaluation
    @torch.inference_mode()
    def evaluate(self, seed: int | None = None) -> float:
        """Deterministic success rate on ``eval_env`` (all envs one episode, held-out seeds).

        Every evaluation plays *fresh* episodes (seeds from ``EVAL_SEED_BASE + iteration *
        num_envs``; deterministic, so a resumed run evaluates the same ones): on one fixed set,
        keeping the best of many evaluations picks the checkpoint that happens to fit that set
        (a run read 100% on its fixed 200 episodes and 93% on lerobot-eval's 100; docs/PPO.md).
        """
        env = self.eval_env
        if seed is None:
            seed = EVAL_SEED_BASE + self.iteration * env.num_envs
        obs, _ = env.reset(seed=seed, options={"curriculum_level": len(env.cfg.levels) - 1})
        done = np.zeros(env.num_envs, dtype=bool)
        success = np.zeros(env.num_envs, dtype=bool)
        for _ in range(env._max_episode_steps):
            a = self.model(self._flat(obs)).clamp(-1, 1).cpu().numpy()
            obs, _, term, trunc, info = env.step(a)
            success |= info["is_success"] & ~done
            done |= term | trunc
            if done.all():
                break
        return float(success.mean())

    # ------------------------------------------------------------------ checkpoints
    def save_checkpoint(self, output_dir: Path, train_config_json: str, processors) -> Path:
        """Write ``checkpoints/<it>`` atomically and point ``last`` at it (rank 0 only)."""
        ckpts = Path(output_dir) / "checkpoints"
        name = f"{self.iteration:06d}"
        final = ckpts / name
        tmp = ckpts / f".tmp_{name}"  # renamed into place when complete
        if self.dist.is_main:
            if tmp.exists():
                shutil.rmtree(tmp)
            pm = tmp / "pretrained_model"
            self.policy.save_pretrained(pm)
            for proc in processors:
                proc.save_pretrained(pm)
            (pm / "train_config.json").write_text(train_config_json)
        self._save_training_state(tmp / "training_state")
        if self.dist.is_main:
            if final.exists():
                shutil.rmtree(final)
            os.replace(tmp, final)
            link_tmp = ckpts / f".last_{os.getpid()}"
            if link_tmp.is_symlink() or link_tmp.exists():
                link_tmp.unlink()
            os.symlink(name, link_tmp)
            os.replace(link_tmp, ckpts / "last")
        if dist.is_initialized():
            dist.barrier()
        return final

    def mark_best(self, output_dir: Path, checkpoint: Path) -> None:
        """Point ``checkpoints/best`` at ``checkpoint`` (atomic symlink swap; rank 0 only)."""
        if not self.dist.is_main:
            return
        ckpts = Path(output_dir) / "checkpoints"
        link_tmp = ckpts / f".best_{os.getpid()}"
        if link_tmp.is_symlink() or link_tmp.exists():
            link_tmp.unlink()
        os.symlink(Path(checkpoint).name, link_tmp)
        os.replace(link_tmp, ckpts / "best")

    def _save_training_state(self, d: Path) -> None:
        """Rank 0 writes everything; the other ranks send it their env state (no shared disk needed)."""
        env_state = self._rank_state()
        if self.dist.world_size > 1:
            gathered: list | None = [None] * self.dist.world_size if self.dist.is_main else None
            dist.gather_object(save_np_bytes(env_state), gathered, dst=0)
        else:
            gathered = [save_np_bytes(env_state)]
        if not self.dist.is_main:
            return
        d.mkdir(parents=True, exist_ok=True)
        for r, blob in enumerate(gathered):
            (d / f"rank{r}_state.safetensors").write_bytes(blob)
        opt = self.ppo.optimizer.state_dict()
        tensors = {}
        for pid, st in opt["state"].items():
            for k, v in st.items():
                tensors[f"{pid}.{k}"] = v if torch.is_tensor(v) else torch.tensor(v)
        save_pt(tensors, str(d / "optimizer_state.safetensors"))
        meta = {
            "iteration": self.iteration, "env_steps": self.env_steps, "wall_s": self.wall_s,
            "learning_rate": self.ppo.learning_rate, "curriculum": self.curriculum.state_dict(),
            "param_groups": opt["param_groups"], "world_size": self.dist.world_size,
            "best_eval": self.best_eval, "best_iteration": self.best_iteration, "reached_target_at": self.reached_target_at,
            "history": self.history,
        }
        (d / "trainer_state.json").write_text(json.dumps(meta))

    def _rank_state(self) -> dict[str, np.ndarray]:
        """This rank's env physics, episode accumulators, RNGs and current observation."""
        env_state = self.env.state_dict()
        env_state.update(
            {"runner.ep_return": self.ep_return, "runner.ep_len": self.ep_len, "runner.phase_flags": self.phase_flags,
             "runner.obs": self.obs.cpu().numpy(),
             "rng.torch_gen": self.torch_gen.get_state().numpy(),
             "rng.numpy": np.frombuffer(json.dumps(self.np_rng.bit_generator.state).encode(), dtype=np.uint8)}
        )
        return {k: np.ascontiguousarray(v) for k, v in env_state.items()}

    def load_checkpoint(self, ckpt: Path) -> None:
        d = Path(ckpt) / "training_state"
        weights = load_pt(str(Path(ckpt) / "pretrained_model" / "model.safetensors"), device=str(self.device))
        missing, unexpected = self.policy.load_state_dict(weights, strict=False)
        if missing or unexpected:
            raise ValueError(f"checkpoint {ckpt} does not match the policy: missing {missing}, unexpected {unexpected}")
        meta = json.loads((d / "trainer_state.json").read_text())
        self.iteration, self.env_steps, self.wall_s = meta["iteration"], meta["env_steps"], meta["wall_s"]
        self.ppo.learning_rate = meta["learning_rate"]
        self.curriculum.load_state_dict(meta["curriculum"])
        self.best_eval, self.reached_target_at = meta.get("best_eval"), meta.get("reached_target_at")
        self.best_iteration = meta.get("best_iteration")
        self.history = meta.get("history", [])
        tensors = load_pt(str(d / "optimizer_state.safetensors"))
        state: dict = {}
        for key, v in tensors.items():
            pid, name = key.split(".", 1)
            state.setdefault(int(pid), {})[name] = v.to(self.device) if name != "step" else v
        self.ppo.optimizer.load_state_dict({"state": state, "param_groups": meta["param_groups"]})
        for g in self.ppo.optimizer.param_groups:
            g["lr"] = self.ppo.learning_rate
        rank_file = d / f"rank{self.dist.rank}_state.safetensors"
        if meta["world_size"] == self.dist.world_size and rank_file.exists():
            st = load_np(str(rank_file))
            self.env.load_state_dict({k: v for k, v in st.items() if not k.startswith(("runner.", "rng."))})
            self.ep_return[:] = st["runner.ep_return"]
            self.ep_len[:] = st["runner.ep_len"]
            self.phase_flags = st["runner.phase_flags"].copy()
            self.obs = torch.from_numpy(st["runner.obs"]).to(self.device)
            self.torch_gen.set_state(torch.from_numpy(st["rng.torch_gen"].copy()))
            self.np_rng.bit_generator.state = json.loads(st["rng.numpy"].tobytes().decode())
        else:
            log.warning(
                "checkpoint was written by %d rank(s), this run has %d: weights, optimiser and curriculum "
                "resume; envs start new episodes", meta["world_size"], self.dist.world_size,
            )
            self.obs = None


def format_stats(it: IterationLog) -> str:
    s = it.stats
    parts = [f"it {it.iteration}", f"lvl {it.curriculum_level}", f"steps {it.env_steps / 1e6:.2f}M"]
    if not math.isnan(s.get("success_rate", float("nan"))):
        parts.append(f"succ {s['success_rate']:.2f}")
    parts.append(f"ret {s.get('mean_return', float('nan')):.1f}")
    parts.append(f"{s['env_steps_per_s']:.0f} sps")
    return " | ".join(parts)
