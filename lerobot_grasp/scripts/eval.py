"""``lerobot-grasp-eval``: success / grasp / lift / hold rates per curriculum level and under shift.

    lerobot-grasp-eval --policy.path=policies/grasp_cube_ppo --env.action_mode=ee_delta_pos_yaw
    lerobot-grasp-eval --policy.type=grasp_expert --suite=all --n_episodes=200
    lerobot-grasp-eval --env.type=stack_blocks --policy.type=stack_expert --suite=levels

The rates are the task's metrics (``eval_metrics``); for ``stack_blocks`` success (= stack
completion of the level's goal), grasp, lift, stack2 and stack3.  ``generalization`` is the task's
shifts (``eval_shifts``): ``stack_blocks`` has none, so a ``levels`` suite only.

Writes ``eval_info.json``, ``report.md`` and ``eval.png`` to ``--output_dir``.
"""

import logging

import draccus
from dataclasses import dataclass, field
from pathlib import Path

from lerobot.configs import parser
from lerobot.configs.policies import PreTrainedConfig
from lerobot.envs.configs import EnvConfig

import lerobot_grasp.plugin  # noqa: F401
from lerobot_grasp.envs.configs import GraspCubeEnv
from lerobot_grasp.eval import HELDOUT_SEED
from lerobot_grasp.scripts import default_env, run_cli

SUITES = ("levels", "generalization", "all")


@dataclass
class EvalConfig:
    env: EnvConfig = field(default_factory=GraspCubeEnv)
    policy: PreTrainedConfig | None = None
    n_episodes: int = 100
    suite: str = "all"
    seed: int = HELDOUT_SEED
    output_dir: Path = Path("outputs/eval")
    num_threads: int | None = None

    def validate(self) -> None:
        path = parser.get_path_arg("policy")
        if path:
            self.policy = PreTrainedConfig.from_pretrained(path, cli_overrides=parser.get_cli_overrides("policy") or [])
            self.policy.pretrained_path = Path(path)
        if self.policy is None:
            raise ValueError("give --policy.path=DIR (a pretrained policy) or --policy.type=TYPE")
        if self.suite not in SUITES:
            raise ValueError(f"suite must be one of {SUITES}, got {self.suite!r}")
        if self.n_episodes < 1:
            raise ValueError(f"n_episodes must be >= 1, got {self.n_episodes}")

    @classmethod
    def __get_path_fields__(cls) -> list[str]:
        return ["policy"]


def evaluate(cfg: EvalConfig) -> dict:
    from tqdm.auto import tqdm

    from lerobot_grasp.eval.evaluate import (
        LeRobotPolicyRunner,
        generalization_conditions,
        level_conditions,
        run_condition,
        task_classes,
        write_report,
    )

    shifts = generalization_conditions(task_classes(cfg.env)[0])
    if cfg.suite == "generalization" and not shifts:
        raise ValueError(f"{cfg.env.type} has no suite 'generalization' (no eval_shifts); use --suite=levels")

    if cfg.policy.pretrained_path:
        runner = LeRobotPolicyRunner.from_pretrained(cfg.policy.pretrained_path, cfg.env, device=cfg.policy.device)
        name = str(cfg.policy.pretrained_path)
    else:
        runner = LeRobotPolicyRunner.from_type(cfg.policy.type, cfg.env, device=cfg.policy.device or "cpu")
        name = f"policy.type={cfg.policy.type}"
    suites = {}
    if cfg.suite in ("levels", "all"):
        suites["levels"] = level_conditions(cfg.env.NUM_LEVELS)
    if cfg.suite in ("generalization", "all") and shifts:
        suites["generalization"] = shifts
    results = {"policy": name, "env": cfg.env.type, "action_mode": cfg.env.action_mode,
               "n_episodes": cfg.n_episodes, "seed": cfg.seed, "suites": {}}
    total = sum(len(v) for v in suites.values())
    with tqdm(total=total, desc="eval", unit="condition") as bar:
        for suite, conds in suites.items():
            rows = []
            for cond in conds:
                rows.append(run_condition(runner, cond, cfg.n_episodes, cfg.env, seed=cfg.seed,
                                          num_threads=cfg.num_threads))
                bar.update(1)
                bar.set_postfix_str(f"{cond.name}: {rows[-1]['success_rate'] * 100:.0f}%")
            results["suites"][suite] = rows
    write_report(results, Path(cfg.output_dir))
    return results


@parser.wrap()
def eval_cli(cfg: EvalConfig) -> None:
    cfg.validate()
    res = evaluate(cfg)
    print((Path(cfg.output_dir) / "report.md").read_text())
    return res


def main() -> None:
    logging.basicConfig(level=logging.WARNING)
    run_cli("lerobot-grasp-eval", eval_cli, default_env=default_env)


if __name__ == "__main__":
    main()
