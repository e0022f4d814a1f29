"""The PPO runner: rollouts on the batched env, updates, curriculum, evaluation, logging,
checkpoints, and ``learn()``: the whole training loop (rsl_rl's ``OnPolicyRunner``).

``learn()`` runs iterations until ``max_iterations``, the ``max_minutes`` budget or an in-training
evaluation reaching ``target_success``; it evaluates every ``eval_freq`` iterations at the last
curriculum level, keeps ``checkpoints/best`` on the best evaluation, writes checkpoints, TensorBoard
scalars, the progress bar, log lines, ``learning_curve.png`` and, at the end, ``train_summary.json``.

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
import statistics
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
from lerobot_grasp.rl.config import RunnerConfig
from lerobot_grasp.rl.ppo import PPO, TrainingDiverged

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


def point_link(folder: Path, link: str, target: str) -> None:
    """Make ``folder/link`` a symlink to ``target`` atomically (a temporary link renamed over it)."""
    tmp = folder / f".{link}_{os.getpid()}"
    if tmp.is_symlink() or tmp.exists():
        tmp.unlink()
    os.symlink(target, tmp)
    os.replace(tmp, folder / link)


def init_distributed(device: str, backend: str | None = None) -> DistInfo:
    """Join the process group torchrun set up (default gloo on CPU, NCCL on GPUs); no-op otherwise."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return DistInfo()
    if not dist.is_initialized():
        dist.init_process_group(backend=backend or ("nccl" if device.startswith("cuda") else "gloo"))
    return DistInfo(dist.get_rank(), dist.get_world_size(), int(os.environ.get("LOCAL_RANK", "0")))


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
    def __init__(self, cfg: RunnerConfig, env, policy, eval_env=None, dist_info: DistInfo | None = None) -> None:
        self.cfg = cfg
        self.env = env
        self.eval_env = eval_env
        self.policy = policy
        self.dist = dist_info or DistInfo()
        self.device = torch.device(policy.config.device)
        self.model = policy.model
        pcfg = policy.config
        self.num_envs = env.num_envs
        obs_dim = sum(pcfg.input_features[k].shape[0] for k in pcfg.observation_keys)
        #: Scripted teacher for the auxiliary BC term (``cfg.expert``), queried on every state.
        self.expert = make_expert(cfg.expert) if cfg.expert else None
        self.curriculum = SuccessCurriculum(cfg.curriculum, len(env.cfg.levels))
        self.np_rng = np.random.default_rng(cfg.seed + 7919 * self.dist.rank)
        #: Action noise and minibatch order (PPO draws from it; saved with every checkpoint).
        self.torch_gen = torch.Generator().manual_seed(cfg.seed + 104729 * self.dist.rank)
        self.ppo = PPO(self.model, pcfg, self.device, generator=self.torch_gen, bc_coef=cfg.bc_coef,
                       bc_decay_iterations=cfg.bc_decay_iterations)
        self.ppo.init_storage(self.num_envs, obs_dim, policy.action_dim, expert_actions=self.expert is not None)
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
        self._sync_parameters()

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

    def _sync_parameters(self) -> None:
        """Every rank starts from rank 0's parameters and observation statistics."""
        if self.dist.world_size > 1:
            for t in list(self.model.parameters()) + list(self.model.buffers()):
                dist.broadcast(t.data, src=0)

    # ------------------------------------------------------------------ rollout
    @torch.inference_mode()
    def rollout(self) -> dict:
        """``num_steps_per_env`` steps of every env into PPO's storage, then the returns; the
        episodes that finished meanwhile (success, level, return, length, phases)."""
        pcfg = self.policy.config
        finished = {"success": [], "level": [], "return": [], "length": [], "grasped": [], "lifted": []}
        if self.obs is None:
            self.env.set_curriculum_level(self.curriculum.sample_levels(self.num_envs, self.np_rng))
            obs, _ = self.env.reset(seed=self.cfg.seed + self.dist.rank * self.num_envs)
            # Randomised initial episode lengths (as rsl_rl): envs finish at different steps, so
            # every iteration sees finished episodes and the batch is not in lock-step.
            self.env.elapsed[:] = self.np_rng.integers(0, self.env._max_episode_steps, size=self.num_envs)
            self.obs = self._flat(obs)
            self.phase_flags = np.zeros((self.num_envs, 2), dtype=bool)
        step_reward_sum = 0.0
        for _ in range(pcfg.num_steps_per_env):
            obs = self.obs
            actions = self.ppo.act(obs, self.expert_actions(obs) if self.expert is not None else None)
            next_obs, reward, term, trunc, info = self.env.step(actions.clamp(-1.0, 1.0).cpu().numpy())
            reward = np.asarray(reward, dtype=np.float64)
            self.ep_return += reward
            step_reward_sum += float(reward.sum())
            self.ep_len += 1
            self.phase_flags[:, 0] |= info["is_grasped"]
            self.phase_flags[:, 1] |= info["is_lifted"]
            self.ppo.process_env_step(reward, term, trunc, self._flat(info["final_obs"]) if trunc.any() else None)
            done = term | trunc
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
        self.ppo.compute_returns(self.obs)
        self.env_steps += pcfg.num_steps_per_env * self.num_envs * self.dist.world_size
        return finished_out

    # ------------------------------------------------------------------ one iteration
    def iterate(self) -> IterationLog:
        t0 = time.perf_counter()
        fin = self.rollout()
        t1 = time.perf_counter()
        stats = self.ppo.update(self.iteration)
        if self.dist.world_size > 1:
            self.check_ranks_in_sync()
        t2 = time.perf_counter()
        level = self.curriculum.level
        self._record_curriculum(fin["level"], fin["success"])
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
            success_rate_at_level=rate_at_level, promoted=bool(promoted), bc_coef=self.ppo.bc_weight(self.iteration),
            mean_step_reward=fin["step_reward"],
        )
        for lv in range(len(self.env.cfg.levels)):
            sel = fin["level"] == lv
            if sel.any():
                stats[f"success_level{lv}"] = float(fin["success"][sel].mean())
                stats[f"grasp_level{lv}"] = float(fin["grasped"][sel].mean())
                stats[f"lift_level{lv}"] = float(fin["lifted"][sel].mean())
        return IterationLog(self.iteration, self.env_steps, self.wall_s, level, stats)

    def _record_curriculum(self, levels: np.ndarray, successes: np.ndarray) -> None:
        """The finished episodes of every rank into the curriculum, so every rank takes the same decision."""
        if self.dist.world_size > 1:
            gathered: list = [None] * self.dist.world_size
            dist.all_gather_object(gathered, (levels, successes))
            levels = np.concatenate([lv for lv, _ in gathered])
            successes = np.concatenate([s for _, s in gathered])
        self.curriculum.record(levels, successes)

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

    # ------------------------------------------------------------------ the training loop
    def learn(self, output_dir: Path, train_config_json: str, processors) -> str:
        """Train until ``max_iterations``, the ``max_minutes`` budget or ``target_success``; returns
        why it stopped (``max_iterations`` | ``target_success`` | ``max_minutes``).

        Evaluates every ``eval_freq`` iterations at the last curriculum level (rank 0, with an
        ``eval_env``; the time is not training time), checkpoints every ``save_freq`` iterations, at
        a new best evaluation (``checkpoints/best``) and when it stops; ``train_config_json`` and
        ``processors`` go into every ``pretrained_model``.
        """
        from lerobot_grasp.rl.plots import plot_learning_curve

        cfg, out, main = self.cfg, Path(output_dir), self.dist.is_main
        out.mkdir(parents=True, exist_ok=True)
        writer = bar = None
        if main:
            from torch.utils.tensorboard import SummaryWriter

            writer = SummaryWriter(str(out / "tensorboard"))
            if cfg.progress_bar:
                from tqdm.auto import tqdm

                bar = tqdm(total=cfg.max_iterations, initial=self.iteration, desc="PPO", unit="it", dynamic_ncols=True)
        budget_s = cfg.max_minutes * 60 if cfg.max_minutes else math.inf
        start_wall = self.wall_s
        stop_reason = "max_iterations"
        try:
            while self.iteration < cfg.max_iterations:
                it = self.iterate()
                new_best = False
                final_level = self.curriculum.level == len(self.env.cfg.levels) - 1
                if self.eval_env is not None and final_level and cfg.eval_freq and it.iteration % cfg.eval_freq == 0:
                    it.stats["eval_success"] = self.evaluate()
                    new_best = self.best_eval is None or it.stats["eval_success"] > self.best_eval
                    self.best_eval = max(self.best_eval or 0.0, it.stats["eval_success"])
                    if cfg.target_success and it.stats["eval_success"] >= cfg.target_success and self.reached_target_at is None:
                        self.reached_target_at = {"iteration": it.iteration, "env_steps": it.env_steps, "wall_s": it.wall_s}
                self.history.append({"iteration": it.iteration, "env_steps": it.env_steps, "wall_s": it.wall_s,
                                     "curriculum_level": it.curriculum_level, **it.stats})
                if main:
                    self._log(it, writer, bar)
                done_target = self.reached_target_at is not None
                over_budget = (self.wall_s - start_wall) >= budget_s
                if new_best or it.iteration % cfg.save_freq == 0 or done_target or over_budget or it.iteration == cfg.max_iterations:
                    saved = self.save_checkpoint(out, train_config_json, processors)
                    if new_best:  # checkpoints/best: the best deterministic evaluation so far
                        self.mark_best(out, saved)
                        self.best_iteration = it.iteration
                    if main:
                        plot_learning_curve(self.history, out / "learning_curve.png")
                if done_target:
                    stop_reason = "target_success"
                    break
                if over_budget:
                    stop_reason = "max_minutes"
                    break
        finally:
            if bar is not None:
                bar.close()
            if writer is not None:
                writer.close()
        if main:
            summary = self.summary(out, stop_reason)
            (out / "train_summary.json").write_text(json.dumps(summary, indent=1))
            log.info("training stopped (%s): %s", stop_reason, summary)
        return stop_reason

    def _log(self, it: IterationLog, writer, bar) -> None:
        """TensorBoard scalars, the progress bar and, every ``log_freq`` iterations or after an
        evaluation, a log line (rank 0)."""
        for k, v in it.stats.items():
            if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
                writer.add_scalar(f"train/{k}", v, it.env_steps)
        writer.add_scalar("train/curriculum_level", it.curriculum_level, it.env_steps)
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(format_stats(it))
        if it.iteration % self.cfg.log_freq == 0 or "eval_success" in it.stats:
            extra = f" | eval {it.stats['eval_success']:.2f}" if "eval_success" in it.stats else ""
            log.info("%s%s", format_stats(it), extra)

    def summary(self, output_dir: Path, stop_reason: str) -> dict:
        """What ``train_summary.json`` holds."""
        best = Path(output_dir) / "checkpoints" / "best"
        return {"stop_reason": stop_reason, "iterations": self.iteration, "env_steps": self.env_steps,
                "train_wall_s": self.wall_s, "final_curriculum_level": self.curriculum.level,
                "best_eval_success": self.best_eval, "best_iteration": self.best_iteration,
                "best_checkpoint": str(best.resolve()) if best.exists() else None,
                "reached_target_at": self.reached_target_at,
                "median_rollout_s": _median(self.history, "rollout_s"),
                "median_update_s": _median(self.history, "update_s"), "versions": _versions()}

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
            point_link(ckpts, "last", name)
        if dist.is_initialized():
            dist.barrier()
        return final

    def mark_best(self, output_dir: Path, checkpoint: Path) -> None:
        """Point ``checkpoints/best`` at ``checkpoint`` (atomic symlink swap; rank 0 only)."""
        if not self.dist.is_main:
            return
        point_link(Path(output_dir) / "checkpoints", "best", Path(checkpoint).name)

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
        tensors, ppo_meta = self.ppo.state_dict()
        save_pt(tensors, str(d / "optimizer_state.safetensors"))
        meta = {
            "iteration": self.iteration, "env_steps": self.env_steps, "wall_s": self.wall_s,
            "learning_rate": ppo_meta["learning_rate"], "curriculum": self.curriculum.state_dict(),
            "param_groups": ppo_meta["param_groups"], "world_size": self.dist.world_size,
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
        self.curriculum.load_state_dict(meta["curriculum"])
        self.best_eval, self.reached_target_at = meta.get("best_eval"), meta.get("reached_target_at")
        self.best_iteration = meta.get("best_iteration")
        self.history = meta.get("history", [])
        self.ppo.load_state_dict(load_pt(str(d / "optimizer_state.safetensors")), meta)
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


def _versions() -> dict[str, str]:
    """What the policy was trained with (model cards name the env version)."""
    import platform

    import lerobot
    import mujoco

    import lerobot_grasp

    return {"lerobot_grasp": lerobot_grasp.__version__, "lerobot": lerobot.__version__, "mujoco": mujoco.__version__,
            "torch": torch.__version__.split("+")[0], "python": platform.python_version()}


def _median(history: list[dict], key: str) -> float | None:
    vals = [r[key] for r in history if key in r]
    return statistics.median(vals) if vals else None
