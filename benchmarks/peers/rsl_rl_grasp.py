"""rsl_rl's PPO (``rsl-rl-lib``) on our batched GraspCube env, with our trainer's settings.

    python benchmarks/peers/rsl_rl_grasp.py --config_path=configs/grasp_cube_ppo.yaml --seed=1 \
        --device=cuda --max_minutes=6 --output_dir=outputs/rsl_rl/seed1

The peer of ``lerobot-grasp-train`` in ``benchmarks/bench_ppo_peers.py``. Everything that is not
the learning algorithm is shared with our trainer, so the comparison isolates the PPO
implementation:

* the same ``ManipulationVectorEnv`` built from the same YAML (env, action mode, num_envs, threads);
* the same success-gated curriculum (``SuccessCurriculum``, promote at > 0.7, replay of lower
  levels), fed with the episodes each iteration finished;
* the same reward scale (``policy.reward_scale``), action clip to [-1, 1], randomised initial
  episode lengths and time-out bootstrapping (rsl_rl's own, from ``extras["time_outs"]``);
* the same network sizes, activation, initial std, running observation normalisation and every
  PPO hyper-parameter (epochs, mini-batches, lr, gamma, lambda, clip, value coef, entropy coef,
  adaptive-KL target, grad-norm clip, clipped value loss, per-mini-batch advantage normalisation);
* the same stopping rule: deterministic success on 100 held-out level-3 episodes, checked every
  5 iterations once the curriculum reaches level 3; evaluation time is not counted.

What differs is what rsl_rl does not have: our bounds loss on the action mean. Output:
``train_summary.json`` in our trainer's format (``reached_target_at``, ``train_wall_s``, mean
rollout and update seconds per iteration).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from rsl_rl.env import VecEnv
from rsl_rl.runners import OnPolicyRunner

from lerobot_grasp.envs.curriculum import SuccessCurriculum


class GraspCubeRslRlEnv(VecEnv):
    """Our batched env behind rsl_rl's ``VecEnv`` interface (observations as one ``policy`` group)."""

    def __init__(self, env, curriculum: SuccessCurriculum, reward_scale: float, seed: int, device: str) -> None:
        self.env = env
        self.curriculum = curriculum
        self.reward_scale = reward_scale
        self.device = torch.device(device)
        self.num_envs = env.num_envs
        self.num_actions = int(env.single_action_space.shape[0])
        self.max_episode_length = int(env._max_episode_steps)
        self.cfg = {"env": "GraspCube (lerobot_grasp)"}
        self.rng = np.random.default_rng(seed + 7919)
        env.set_curriculum_level(curriculum.sample_levels(self.num_envs, self.rng))
        obs, _ = env.reset(seed=seed)
        # Randomised initial episode lengths, as our trainer (and rsl_rl's init_at_random_ep_len).
        env.elapsed[:] = self.rng.integers(0, self.max_episode_length, size=self.num_envs)
        self.episode_length_buf = torch.as_tensor(env.elapsed, device=self.device)
        self.obs = self._td(obs)
        self.finished_level: list[np.ndarray] = []
        self.finished_success: list[np.ndarray] = []
        self.reward_sum, self.reward_n = 0.0, 0

    def _td(self, obs: dict) -> TensorDict:
        x = np.concatenate([obs["agent_pos"], obs["environment_state"]], axis=1)
        return TensorDict({"policy": torch.from_numpy(x).to(self.device, torch.float32)}, batch_size=[self.num_envs])

    def get_observations(self) -> TensorDict:
        return self.obs

    def step(self, actions: torch.Tensor):
        obs, reward, term, trunc, info = self.env.step(actions.clamp(-1.0, 1.0).cpu().numpy())
        done = term | trunc
        if done.any():
            fi = info["final_info"]
            self.finished_level.append(fi["curriculum_level"][done])
            self.finished_success.append(fi["is_success"][done])
        self.obs = self._td(obs)
        self.reward_sum += float(np.sum(reward))
        self.reward_n += self.num_envs
        r = torch.from_numpy(np.asarray(reward) * self.reward_scale).to(self.device, torch.float32)
        extras = {"time_outs": torch.from_numpy(trunc & ~term).to(self.device), "log": {}}
        return self.obs, r, torch.from_numpy(done).to(self.device), extras

    def end_iteration(self) -> None:
        """Feed the iteration's finished episodes to the curriculum and resample per-env levels."""
        if self.finished_level:
            lv, ok = np.concatenate(self.finished_level), np.concatenate(self.finished_success)
            at = lv == self.curriculum.level
            self.curriculum.episodes += int(at.sum())
            self.curriculum.successes += int(ok[at].sum())
        self.finished_level, self.finished_success = [], []
        self.curriculum.update()
        self.env.set_curriculum_level(self.curriculum.sample_levels(self.num_envs, self.rng))


def rsl_rl_train_cfg(pcfg) -> dict:
    """rsl_rl's runner config carrying our ``GraspPPOConfig``'s values."""
    model = {"class_name": "rsl_rl.models.MLPModel", "activation": pcfg.activation,
             "obs_normalization": pcfg.obs_normalization}
    return {
        "num_steps_per_env": pcfg.num_steps_per_env,
        "save_interval": 10**9,
        "obs_groups": {"actor": ["policy"], "critic": ["policy"]},
        "actor": {**model, "hidden_dims": list(pcfg.actor_hidden_dims),
                  "distribution_cfg": {"class_name": "rsl_rl.modules.GaussianDistribution",
                                       "init_std": pcfg.init_noise_std}},
        "critic": {**model, "hidden_dims": list(pcfg.critic_hidden_dims)},
        "algorithm": {
            "class_name": "rsl_rl.algorithms.PPO",
            "num_learning_epochs": pcfg.num_learning_epochs, "num_mini_batches": pcfg.num_mini_batches,
            "clip_param": pcfg.clip_param, "gamma": pcfg.gamma, "lam": pcfg.lam,
            "value_loss_coef": pcfg.value_loss_coef, "entropy_coef": pcfg.entropy_coef,
            "learning_rate": pcfg.learning_rate, "max_grad_norm": pcfg.max_grad_norm,
            "use_clipped_value_loss": pcfg.use_clipped_value_loss, "schedule": pcfg.schedule,
            "desired_kl": pcfg.desired_kl, "normalize_advantage_per_mini_batch": True,
        },
    }


@torch.inference_mode()
def evaluate(policy, eval_env, device, seed: int = 10_000_000) -> float:
    """Deterministic success on held-out final-level episodes (as ``PPORunner.evaluate``)."""
    obs, _ = eval_env.reset(seed=seed, options={"curriculum_level": len(eval_env.cfg.levels) - 1})
    done = np.zeros(eval_env.num_envs, dtype=bool)
    success = np.zeros(eval_env.num_envs, dtype=bool)
    for _ in range(eval_env._max_episode_steps):
        x = torch.from_numpy(np.concatenate([obs["agent_pos"], obs["environment_state"]], 1)).to(device, torch.float32)
        obs, _, term, trunc, info = eval_env.step(policy(TensorDict({"policy": x}, batch_size=[len(x)])).clamp(-1, 1).cpu().numpy())
        success |= info["is_success"] & ~done
        done |= term | trunc
        if done.all():
            break
    return float(success.mean())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config_path", default="configs/grasp_cube_ppo.yaml")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--device", default="cpu")
    p.add_argument("--max_minutes", type=float, default=15.0)
    p.add_argument("--target_success", type=float, default=0.95)
    p.add_argument("--eval_freq", type=int, default=5)
    p.add_argument("--output_dir", type=Path, required=True)
    args = p.parse_args()

    import draccus

    from lerobot_grasp import plugin  # noqa: F401  (registers env and policy types)
    from lerobot_grasp.scripts.train import TrainPPOConfig

    with draccus.config_type("yaml"):
        cfg = draccus.parse(TrainPPOConfig, config_path=args.config_path,
                            args=[f"--seed={args.seed}", f"--policy.device={args.device}"])
    cfg.validate()
    torch.manual_seed(args.seed)
    pcfg = cfg.policy
    env = cfg.env.make_batched(cfg.num_envs, autoreset=True, num_threads=cfg.num_threads)
    eval_env = cfg.env.make_batched(cfg.eval_episodes, num_threads=cfg.num_threads)
    curriculum = SuccessCurriculum(cfg.curriculum, len(env.cfg.levels))
    venv = GraspCubeRslRlEnv(env, curriculum, pcfg.reward_scale, args.seed, args.device)
    runner = OnPolicyRunner(venv, rsl_rl_train_cfg(pcfg), log_dir=None, device=args.device)

    update_s: list[float] = []
    update = runner.alg.update

    def timed_update():
        t = time.perf_counter()
        out = update()
        if torch.cuda.is_available() and args.device.startswith("cuda"):
            torch.cuda.synchronize()
        update_s.append(time.perf_counter() - t)
        return out

    runner.alg.update = timed_update
    budget = args.max_minutes * 60
    wall = 0.0
    it = 0
    env_steps = 0
    history, reached = [], None
    final = len(env.cfg.levels) - 1
    while wall < budget and it < cfg.max_iterations:
        t0 = time.perf_counter()
        runner.learn(num_learning_iterations=1)
        venv.end_iteration()
        wall += time.perf_counter() - t0
        it += 1
        env_steps += pcfg.num_steps_per_env * venv.num_envs
        row = {"iteration": it, "env_steps": env_steps, "wall_s": wall, "curriculum_level": curriculum.level,
               "mean_step_reward": venv.reward_sum / max(venv.reward_n, 1)}
        venv.reward_sum, venv.reward_n = 0.0, 0
        if curriculum.level == final and it % args.eval_freq == 0:
            row["eval_success"] = evaluate(runner.get_inference_policy(args.device), eval_env, args.device)
            runner.alg.train_mode()
            print(json.dumps(row), flush=True)
            if row["eval_success"] >= args.target_success:
                reached = {"iteration": it, "env_steps": env_steps, "wall_s": wall}
                history.append(row)
                break
        elif it % 20 == 0:
            print(json.dumps(row), flush=True)
        history.append(row)
    args.output_dir.mkdir(parents=True, exist_ok=True)
    summary = {"trainer": "rsl_rl", "rsl_rl_version": __import__("importlib.metadata").metadata.version("rsl-rl-lib"),
               "stop_reason": "target_success" if reached else "max_minutes", "iterations": it,
               "env_steps": env_steps, "train_wall_s": wall, "final_curriculum_level": curriculum.level,
               "best_eval_success": max((r["eval_success"] for r in history if "eval_success" in r), default=None),
               "reached_target_at": reached, "median_update_s": statistics.median(update_s) if update_s else None,
               "history": history}
    (args.output_dir / "train_summary.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps({k: v for k, v in summary.items() if k != "history"}))
    sys.stdout.flush()


if __name__ == "__main__":
    main()
