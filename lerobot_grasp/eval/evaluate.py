"""Evaluation of any LeRobot policy on a lerobot_grasp task, per curriculum level and under shift.

Runs through LeRobot's own observation preprocessing and the policy's saved processors, on the
batched env, with held-out seeds (disjoint from training's).  Per condition: the task's metrics
("ever happened in the episode"; GraspCube: success, grasp, lift, hold; StackBlocks: success =
stack completion of the level, grasp, lift, stack2, stack3), each with a Wilson 95% interval.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from lerobot_grasp.envs.tasks.grasp_cube import (
    CurriculumLevel,
    DomainRandomization,
    default_levels,
)
from lerobot_grasp.envs.vector_env import ManipulationVectorEnv

HELDOUT_SEED = 20_000_000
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
    name: str
    level: int
    #: Curriculum table of the condition (GraspCube's by default); None: the task's own default.
    levels: list[CurriculumLevel] | None = field(default_factory=default_levels)
    randomization: DomainRandomization | None = None
    description: str = ""


def level_conditions(num_levels: int = 4, task_default_levels: bool = False) -> list[Condition]:
    extra = {"levels": None} if task_default_levels else {}
    return [Condition(f"level{lv}", lv, description=f"curriculum level {lv} (training distribution)", **extra)
            for lv in range(num_levels)]


def generalization_conditions() -> list[Condition]:
    """Shifts the policy never saw in training (DR ranges are HELDOUT's, outside TRAIN's)."""
    wide = default_levels() + [CurriculumLevel(pos_range=0.25, rot_range=3.14, num_distractors=0, pos_range_min=0.2)]
    return [
        Condition("positions_outside", 4, levels=wide,
                  description="cube 0.20-0.25 m from the nominal position on one axis (training: <= 0.20)"),
        Condition("cube_size_4-6cm", 2, randomization=DomainRandomization((0.04, 0.06), (1.0, 1.0), (1.0, 1.0)),
                  description="cube edge 4-6 cm (training: 5 cm)"),
        Condition("mass_x0.5-2", 2, randomization=DomainRandomization((0.05, 0.05), (0.5, 2.0), (1.0, 1.0)),
                  description="cube mass x0.5-x2"),
        Condition("friction_x0.5-1.5", 2, randomization=DomainRandomization((0.05, 0.05), (1.0, 1.0), (0.5, 1.5)),
                  description="cube friction x0.5-x1.5"),
        Condition("distractors_all_shifts", 3, randomization=DomainRandomization((0.04, 0.06), (0.5, 2.0), (0.5, 1.5)),
                  description="level 3 clutter with every held-out shift at once"),
    ]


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
    config ``env_cfg`` (its task options; level, DR and reset mode come from ``cond``)."""
    task_cls, cfg_cls = task_classes(env_cfg)
    env_kwargs = env_kwargs_from_config(env_cfg)
    extra = {}
    if cond.levels is not None:
        extra["levels"] = cond.levels
    if cond.randomization is not None:
        extra["custom_randomization"] = cond.randomization
    cfg = cfg_cls(**env_kwargs, curriculum_level=cond.level, **extra)
    metrics = task_metrics(task_cls)
    env = ManipulationVectorEnv(task_cls, cfg, num_envs=n_episodes, render_mode=None, autoreset=False,
                                num_threads=num_threads)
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


def env_kwargs_from_config(env_cfg) -> dict:
    """Task-config fields that the LeRobot env config sets (not the level, DR or reset mode:
    evaluation sets those per condition, and always starts from scratch)."""
    cfg_cls = task_classes(env_cfg)[1]
    kw = env_cfg.task_kwargs()
    for k in ("curriculum_level", "randomization", "intermediate_starts", "levels"):
        kw.pop(k, None)
    return {k: v for k, v in kw.items() if k in {f.name for f in dataclasses.fields(cfg_cls)}}
