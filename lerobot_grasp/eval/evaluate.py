"""Evaluation of any LeRobot policy on a lerobot_grasp task, per curriculum level and under shift.

Runs through LeRobot's own observation preprocessing and the policy's saved processors, on the
batched env, with held-out seeds (disjoint from training's).  Per condition: the task's
``eval_metrics`` ("ever happened in the episode"; GraspCube: success, grasp, lift, hold;
StackBlocks: success = stack completion of the level, grasp, lift, stack2, stack3), each with a
Wilson 95% interval.  Suites: ``levels`` (every curriculum level, the task's own tables) and
``generalization`` (the task's ``eval_shifts``: GraspCube has some, StackBlocks none).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from lerobot_grasp.eval import HELDOUT_SEED


def task_metrics(task_cls) -> dict[str, str]:
    """Metric name -> info key of a task (every task declares ``eval_metrics``)."""
    return dict(task_cls.eval_metrics)


def task_classes(env_cfg):
    """(task class, task config class) behind a LeRobot env config."""
    from lerobot_grasp.envs.registration import TASKS

    if env_cfg.gym_id not in TASKS:
        raise ValueError(f"lerobot-grasp-eval evaluates lerobot_grasp tasks {sorted(TASKS)}, got {env_cfg.gym_id!r}")
    return TASKS[env_cfg.gym_id]


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a binomial proportion."""
    if n == 0:
        return (float("nan"), float("nan"))
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


@dataclass
class Condition:
    """One evaluation setting: a curriculum level of a curriculum table, plus task-config overrides."""

    name: str
    level: int
    #: Curriculum table of the condition; None: the task's own default.
    levels: list | None = None
    #: Task-config fields of the condition (e.g. GraspCube's ``custom_randomization``).
    overrides: dict = field(default_factory=dict)
    description: str = ""


def level_conditions(num_levels: int) -> list[Condition]:
    """Every curriculum level of the task's own table."""
    return [Condition(f"level{lv}", lv, description=f"curriculum level {lv} (training distribution)")
            for lv in range(num_levels)]


def generalization_conditions(task_cls) -> list[Condition]:
    """The task's shifts it never saw in training (``Task.eval_shifts``; empty: no such suite)."""
    return [Condition(**shift) for shift in task_cls.eval_shifts()]


class LeRobotPolicyRunner:
    """Wraps a LeRobot policy + its processors into ``act(obs_dict) -> np.ndarray``."""

    def __init__(self, policy, preprocessor, postprocessor, env_cfg) -> None:
        self.policy, self.pre, self.post, self.env_cfg = policy, preprocessor, postprocessor, env_cfg

    @classmethod
    def from_pretrained(cls, path: str | Path, env_cfg, device: str | None = None):
        from lerobot.configs.policies import PreTrainedConfig
        from lerobot.policies.factory import make_policy, make_pre_post_processors

        cfg = PreTrainedConfig.from_pretrained(str(path))
        cfg.pretrained_path = Path(path)
        if device:
            cfg.device = device
        policy = make_policy(cfg, env_cfg=env_cfg)
        policy.eval()
        pre, post = make_pre_post_processors(
            policy_cfg=cfg, pretrained_path=str(path),
            preprocessor_overrides={"device_processor": {"device": str(cfg.device)}},
        )
        return cls(policy, pre, post, env_cfg)

    @classmethod
    def from_type(cls, policy_type: str, env_cfg, device: str = "cpu"):
        from lerobot.configs.policies import PreTrainedConfig
        from lerobot.policies.factory import make_policy, make_pre_post_processors

        cfg = PreTrainedConfig.get_choice_class(policy_type)(device=device)
        policy = make_policy(cfg, env_cfg=env_cfg)
        pre, post = make_pre_post_processors(policy_cfg=cfg)
        return cls(policy, pre, post, env_cfg)

    def reset(self) -> None:
        self.policy.reset()

    @torch.inference_mode()
    def act(self, obs: dict, task: str) -> np.ndarray:
        from lerobot.envs.utils import preprocess_observation

        batch = preprocess_observation(obs)
        batch["task"] = [task] * len(obs["agent_pos"])
        batch = self.pre(batch)
        action = self.post(self.policy.select_action(batch))
        return action.to("cpu").numpy()


def run_condition(runner: LeRobotPolicyRunner, cond: Condition, n_episodes: int, env_cfg,
                  seed: int = HELDOUT_SEED, num_threads: int | None = None) -> dict:
    """Run ``n_episodes`` held-out episodes of condition ``cond`` in the task behind the LeRobot env
    config ``env_cfg`` (its task options; level, curriculum table and domain randomisation come
    from ``cond``, else the task's defaults; episodes start from scratch)."""
    task_cls, cfg_cls = task_classes(env_cfg)
    defaults = cfg_cls()  # the env config's curriculum table and DR preset do not apply here
    overrides = {k: getattr(defaults, k) for k in ("levels", "randomization") if k in env_cfg.task_kwargs()}
    if cond.levels is not None:
        overrides["levels"] = cond.levels
    overrides.update(cond.overrides, curriculum_level=cond.level)
    metrics = task_metrics(task_cls)
    env = env_cfg.make_batched(n_episodes, evaluation=True, num_threads=num_threads, **overrides)
    try:
        obs, _ = env.reset(seed=seed)
        runner.reset()
        done = np.zeros(n_episodes, dtype=bool)
        ever = {m: np.zeros(n_episodes, dtype=bool) for m in metrics}
        for _ in range(env._max_episode_steps):
            obs, _, term, trunc, info = env.step(runner.act(obs, env.task_description))
            live = ~done
            for m, key in metrics.items():
                ever[m] |= info[key] & live
            done |= term | trunc
            if done.all():
                break
    finally:
        env.close()
    out = {"condition": cond.name, "description": cond.description, "n_episodes": n_episodes,
           "curriculum_level": cond.level, "metrics": list(metrics)}
    for m in metrics:
        k = int(ever[m].sum())
        lo, hi = wilson_interval(k, n_episodes)
        out[f"{m}_rate"], out[f"{m}_ci95"] = k / n_episodes, [lo, hi]
    return out


def write_report(results: dict, out_dir: Path) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "eval_info.json").write_text(json.dumps(results, indent=1))
    lines = [f"# Evaluation: {results['policy']}", "", f"env: `{results['env']}`, {results['n_episodes']} episodes per "
             f"condition, held-out seeds from {results['seed']}, deterministic actions.", ""]
    for suite, rows in results["suites"].items():
        metrics = rows[0]["metrics"] if rows else []
        lines += [f"## {suite}", "", "| condition | " + " | ".join(metrics) + " |", "|---" * (len(metrics) + 1) + "|"]
        for r in rows:
            cells = [f"{r[f'{m}_rate'] * 100:.0f}% [{r[f'{m}_ci95'][0] * 100:.0f}, {r[f'{m}_ci95'][1] * 100:.0f}]" for m in metrics]
            lines.append(f"| {r['condition']} ({r['description']}) | " + " | ".join(cells) + " |")
        lines.append("")
    lines.append("Rates are 'happened at least once in the episode'; brackets are Wilson 95% intervals.")
    (out_dir / "report.md").write_text("\n".join(lines) + "\n")
    _plot(results, out_dir / "eval.png")


def _plot(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for rows in results["suites"].values() for r in rows]
    metrics = rows[0]["metrics"] if rows else []
    fig, ax = plt.subplots(figsize=(max(6, 1.3 * len(rows)), 4))
    width = 0.8 / len(metrics)
    x = np.arange(len(rows))
    for i, m in enumerate(metrics):
        rates = np.array([r[f"{m}_rate"] for r in rows])
        lo = np.maximum(0.0, rates - np.array([r[f"{m}_ci95"][0] for r in rows]))
        hi = np.maximum(0.0, np.array([r[f"{m}_ci95"][1] for r in rows]) - rates)
        ax.bar(x + (i - (len(metrics) - 1) / 2) * width, rates, width, yerr=[lo, hi], capsize=2, label=m)
    ax.set_xticks(x, [r["condition"] for r in rows], rotation=30, ha="right", fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("rate (95% CI)")
    ax.legend(ncol=len(metrics), fontsize=8, loc="lower left")
    ax.set_title(results["policy"])
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)

