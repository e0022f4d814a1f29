"""``lerobot-grasp-train``: PPO on a lerobot_grasp task, in lerobot-train's CLI style.

    lerobot-grasp-train --config_path=configs/grasp_cube_ppo.yaml
    lerobot-grasp-train --env.type=grasp_cube --num_envs=2048 --max_iterations=5000   # the spec's line
    lerobot-grasp-train --config_path=... --max_minutes=10 --output_dir=outputs/run1
    lerobot-grasp-train --output_dir=outputs/run1 --resume=true
    lerobot-grasp-train --config_path=... --policy.path=DIR     # start from a (BC-)pretrained policy
    torchrun --nproc_per_node=K $(which lerobot-grasp-train) ...  # K ranks, one env batch each
"""


import copy
import datetime as dt
import json
import logging
import math
import statistics
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import draccus
import torch
from lerobot.configs import parser
from lerobot.configs.policies import PreTrainedConfig
from lerobot.envs.configs import EnvConfig
from lerobot.envs.utils import env_to_policy_features
from lerobot.utils.constants import ACTION

import lerobot_grasp.plugin  # noqa: F401  (registers env and policy types)
from lerobot_grasp.scripts import arg_value, is_true, policy_env_type, run_cli
from lerobot_grasp.envs.configs import GraspCubeEnv
from lerobot_grasp.envs.curriculum import CurriculumConfig
from lerobot_grasp.policies.grasp_ppo.configuration_grasp_ppo import GraspPPOConfig

log = logging.getLogger("lerobot_grasp.train")


#: The env of TrainPPOConfig (also what ``--env.*`` flags without ``--env.type`` refer to).
DEFAULT_ENV = {"type": "grasp_cube", "action_mode": "ee_delta_pos_yaw"}


@dataclass
class TrainPPOConfig:
    env: EnvConfig = field(default_factory=lambda: GraspCubeEnv(action_mode=DEFAULT_ENV["action_mode"]))
    policy: GraspPPOConfig = field(default_factory=GraspPPOConfig)
    num_envs: int = 2048
    max_iterations: int = 5000
    #: Wall-clock budget in minutes (stops after the iteration that crosses it); None = no limit.
    max_minutes: float | None = None
    seed: int = 1
    output_dir: Path | None = None
    resume: bool = False
    save_freq: int = 50  # iterations between checkpoints
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    #: Deterministic evaluation at the last curriculum level every ``eval_freq`` iterations
    #: (0: never) on ``eval_episodes`` held-out episodes; training stops once it reaches
    #: ``target_success`` (None: never stop early).
    eval_freq: int = 10
    eval_episodes: int = 100
    target_success: float | None = None
    num_threads: int | None = None
    #: torch.distributed backend under torchrun: None = NCCL for a CUDA policy, gloo for CPU.
    dist_backend: str | None = None
    progress_bar: bool = True
    log_freq: int = 10  # iterations between log lines
    #: Auxiliary behaviour cloning (DAgger-style): a scripted expert (``stack_expert``) labels
    #: every state of the rollouts and PPO's loss adds ``bc_coef * |mean action - expert|^2``,
    #: decayed linearly to 0 over ``bc_decay_iterations`` (0: constant).  Off by default
    #: (``expert: null``); configs/stack_blocks_ppo.yaml turns it on.
    expert: str | None = None
    bc_coef: float = 0.0
    bc_decay_iterations: int = 0

    def validate(self) -> None:
        policy_path = parser.get_path_arg("policy")
        if policy_path:
            overrides = parser.get_cli_overrides("policy") or []
            self.policy = PreTrainedConfig.from_pretrained(policy_path, cli_overrides=overrides)
            self.policy.pretrained_path = Path(policy_path)
        if not isinstance(self.policy, GraspPPOConfig):
            raise ValueError(f"lerobot-grasp-train trains policy.type=grasp_ppo, got {self.policy.type!r}")
        checks = [
            (self.num_envs >= 1, f"num_envs must be >= 1, got {self.num_envs}"),
            (self.max_iterations >= 1, f"max_iterations must be >= 1, got {self.max_iterations}"),
            (self.max_minutes is None or self.max_minutes > 0, f"max_minutes must be > 0, got {self.max_minutes}"),
            (self.save_freq >= 1, f"save_freq must be >= 1, got {self.save_freq}"),
            (self.eval_freq >= 0, f"eval_freq must be >= 0, got {self.eval_freq}"),
            (self.target_success is None or 0 < self.target_success <= 1, "target_success must be in (0, 1]"),
            (self.dist_backend in (None, "nccl", "gloo"), f"dist_backend must be nccl or gloo, got {self.dist_backend!r}"),
            (self.num_envs * self.policy.num_steps_per_env >= self.policy.num_mini_batches,
             "num_envs * policy.num_steps_per_env must be >= policy.num_mini_batches"),
            (self.bc_coef >= 0, f"bc_coef must be >= 0, got {self.bc_coef}"),
            (self.bc_decay_iterations >= 0, f"bc_decay_iterations must be >= 0, got {self.bc_decay_iterations}"),
            (self.expert is None or self.bc_coef > 0, "expert is set but bc_coef is 0: set bc_coef > 0 (or expert: null)"),
        ]
        for ok, msg in checks:
            if not ok:
                raise ValueError(msg)
        if self.policy.push_to_hub and not self.policy.repo_id:
            raise ValueError("--policy.push_to_hub=true needs --policy.repo_id=user/name")
        if self.env.vectorization != "batched":
            raise ValueError("lerobot-grasp-train needs env.vectorization=batched")
        if self.output_dir is None:
            if self.resume:
                raise ValueError("--resume=true needs --output_dir=<the run to resume>")
            stamp = dt.datetime.now().strftime("%Y-%m-%d/%H-%M-%S")
            self.output_dir = Path("outputs/train") / f"{stamp}_{self.env.type}_ppo"
        self.curriculum.validate(self.env.NUM_LEVELS)

    @classmethod
    def __get_path_fields__(cls) -> list[str]:
        return ["policy"]


def _make_env(cfg: TrainPPOConfig, num_envs: int, autoreset: bool = True, evaluation: bool = False):
    import gymnasium as gym

    kwargs = {**cfg.env.gym_kwargs, "num_threads": cfg.num_threads, "autoreset": autoreset, "render_mode": None}
    if evaluation and "intermediate_starts" in kwargs:  # evaluate from scratch, never mid-task
        kwargs["intermediate_starts"] = False
    return gym.make_vec(cfg.env.gym_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)


def build(cfg: TrainPPOConfig):
    """Env, policy and runner for a validated config."""
    from lerobot_grasp.policies.grasp_ppo.modeling_grasp_ppo import GraspPPOPolicy
    from lerobot_grasp.rl.runner import PPORunner, init_distributed

    pcfg = cfg.policy
    dist_info = init_distributed(pcfg.device, cfg.dist_backend)
    if dist_info.world_size > 1 and pcfg.device.startswith("cuda"):
        # One GPU per rank; with fewer GPUs than ranks, ranks share them round-robin (gloo only:
        # NCCL refuses two ranks on one GPU).
        pcfg.device = f"cuda:{dist_info.local_rank % torch.cuda.device_count()}"
        torch.cuda.set_device(pcfg.device)
    torch.manual_seed(cfg.seed + dist_info.rank)
    env = _make_env(cfg, cfg.num_envs)
    features = env_to_policy_features(cfg.env)
    if pcfg.pretrained_path:
        want = pcfg.action_feature.shape if pcfg.action_feature else None
        have = features[ACTION].shape
        if want != have:
            raise ValueError(
                f"the pretrained policy acts in {want} but env.action_mode={cfg.env.action_mode!r} has actions "
                f"{have}; pass the --env.action_mode the policy was trained with"
            )
        policy = GraspPPOPolicy.from_pretrained(pcfg.pretrained_path, config=pcfg)
    else:
        pcfg.input_features = {k: f for k, f in features.items() if k != ACTION}
        pcfg.output_features = {ACTION: features[ACTION]}
        policy = GraspPPOPolicy(pcfg)
    policy.to(pcfg.device).train()
    eval_env = _make_env(cfg, cfg.eval_episodes, autoreset=False, evaluation=True) if (dist_info.is_main and cfg.eval_freq) else None
    runner = PPORunner(cfg, env, policy, eval_env=eval_env, dist_info=dist_info)
    runner._sync_parameters()
    return runner


def portable_config(policy_cfg: GraspPPOConfig) -> GraspPPOConfig:
    """A copy of ``policy_cfg`` on device ``cpu``, for the processors a checkpoint saves.

    LeRobot sets the runtime device when it loads processors; one saved as ``cuda`` fails to load
    on a host without CUDA.
    """
    out = copy.deepcopy(policy_cfg)
    out.device = "cpu"
    return out


def _train_config_json(cfg: TrainPPOConfig) -> str:
    return json.dumps(draccus.encode(cfg), indent=2, default=str)


def train(cfg: TrainPPOConfig) -> Path:
    """Run PPO; returns the path of the last checkpoint.

    ``checkpoints/last`` is the newest checkpoint (what ``--resume`` continues); ``checkpoints/best``
    the one with the best in-training evaluation at the last curriculum level (what the main job
    evaluates and what we ship: a policy can collapse after its best evaluation).
    """
    from lerobot_grasp.policies.grasp_ppo.processor_grasp_ppo import make_grasp_ppo_pre_post_processors
    from lerobot_grasp.rl.plots import plot_learning_curve
    from lerobot_grasp.rl.runner import format_stats

    out = Path(cfg.output_dir)
    last = out / "checkpoints" / "last"
    if not cfg.resume and last.exists():
        raise FileExistsError(f"{out} already holds a run; pass --resume=true to continue it or a new --output_dir")
    if cfg.resume and not last.exists():
        raise FileNotFoundError(f"--resume=true but {last} does not exist")
    runner = build(cfg)
    if cfg.resume:
        runner.load_checkpoint(last.resolve())
        log.info("resumed from %s at iteration %d", last.resolve(), runner.iteration)
    main = runner.dist.is_main
    out.mkdir(parents=True, exist_ok=True)
    processors = make_grasp_ppo_pre_post_processors(portable_config(runner.policy.config))
    train_json = _train_config_json(cfg)
    writer = None
    if main:
        from torch.utils.tensorboard import SummaryWriter

        writer = SummaryWriter(str(out / "tensorboard"))
    bar = None
    if main and cfg.progress_bar:
        from tqdm.auto import tqdm

        bar = tqdm(total=cfg.max_iterations, initial=runner.iteration, desc="PPO", unit="it", dynamic_ncols=True)
    budget_s = cfg.max_minutes * 60 if cfg.max_minutes else math.inf
    start_wall = runner.wall_s
    t_start = time.perf_counter()
    stop_reason = "max_iterations"
    try:
        while runner.iteration < cfg.max_iterations:
            it = runner.iterate()
            new_best = False
            final_level = runner.curriculum.level == len(runner.env.cfg.levels) - 1
            if runner.eval_env is not None and final_level and cfg.eval_freq and it.iteration % cfg.eval_freq == 0:
                t_e = time.perf_counter()
                it.stats["eval_success"] = runner.evaluate()
                t_start += time.perf_counter() - t_e  # evaluation time is not training time
                new_best = runner.best_eval is None or it.stats["eval_success"] > runner.best_eval
                runner.best_eval = max(runner.best_eval or 0.0, it.stats["eval_success"])
                if cfg.target_success and it.stats["eval_success"] >= cfg.target_success and runner.reached_target_at is None:
                    runner.reached_target_at = {"iteration": it.iteration, "env_steps": it.env_steps, "wall_s": it.wall_s}
            record = {"iteration": it.iteration, "env_steps": it.env_steps, "wall_s": it.wall_s,
                      "curriculum_level": it.curriculum_level, **it.stats}
            runner.history.append(record)
            if main:
                for k, v in it.stats.items():
                    if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
                        writer.add_scalar(f"train/{k}", v, it.env_steps)
                writer.add_scalar("train/curriculum_level", it.curriculum_level, it.env_steps)
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix_str(format_stats(it))
                if it.iteration % cfg.log_freq == 0 or "eval_success" in it.stats:
                    extra = f" | eval {it.stats['eval_success']:.2f}" if "eval_success" in it.stats else ""
                    log.info("%s%s", format_stats(it), extra)
            done_target = runner.reached_target_at is not None
            over_budget = (runner.wall_s - start_wall) >= budget_s
            if new_best or it.iteration % cfg.save_freq == 0 or done_target or over_budget or it.iteration == cfg.max_iterations:
                saved = runner.save_checkpoint(out, train_json, processors)
                if new_best:  # checkpoints/best: the best deterministic evaluation so far
                    runner.mark_best(out, saved)
                    runner.best_iteration = it.iteration
                if main:
                    plot_learning_curve(runner.history, out / "learning_curve.png")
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
        summary = {"stop_reason": stop_reason, "iterations": runner.iteration, "env_steps": runner.env_steps,
                   "train_wall_s": runner.wall_s, "final_curriculum_level": runner.curriculum.level,
                   "best_eval_success": runner.best_eval, "best_iteration": runner.best_iteration,
                   "best_checkpoint": str((out / "checkpoints" / "best").resolve()) if (out / "checkpoints" / "best").exists() else None,
                   "reached_target_at": runner.reached_target_at,
                   "median_rollout_s": _median(runner.history, "rollout_s"),
                   "median_update_s": _median(runner.history, "update_s"), "versions": _versions()}
        (out / "train_summary.json").write_text(json.dumps(summary, indent=1))
        log.info("training stopped (%s): %s", stop_reason, summary)
        if cfg.policy.push_to_hub:  # --policy.push_to_hub=true --policy.repo_id=user/name
            from lerobot_grasp.datasets.hub import policy_card, push_policy
            from lerobot_grasp.datasets.cards import command_line

            pretrained = (out / "checkpoints" / "last" / "pretrained_model").resolve()
            card = policy_card(pretrained, cfg.policy.repo_id, command=command_line())
            log.info("pushed to %s", push_policy(pretrained, cfg.policy.repo_id, private=bool(cfg.policy.private), card=card))
    return out / "checkpoints" / "last"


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


def resume_config(cfg: TrainPPOConfig, argv: list[str]) -> TrainPPOConfig:
    """The saved config of the run in ``cfg.output_dir``, with this command line's flags on top."""
    if cfg.output_dir is None:
        raise ValueError("--resume=true needs --output_dir=<the run to resume>")
    saved = Path(cfg.output_dir) / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
    if not saved.exists():
        raise FileNotFoundError(f"--resume=true but {saved} does not exist (no checkpoint in {cfg.output_dir})")
    args = [a for a in argv if not a.startswith("--config_path")]
    return draccus.parse(config_class=TrainPPOConfig, config_path=str(saved), args=args)


def default_env(args: list[str]) -> tuple[dict[str, str], list[Path]]:
    """The env that ``--env.*`` flags without ``--env.type`` mean: TrainPPOConfig's default env.

    A ``--policy.path`` trained on a task: that task (action mode from the policy); a resumed run
    (``--resume=true --output_dir=D``): its saved config names the env, nothing is added.
    """
    output_dir = arg_value(args, "output_dir")
    resumed = [Path(output_dir) / "checkpoints" / "last" / "pretrained_model" / "train_config.json"] \
        if output_dir and is_true(arg_value(args, "resume")) else []
    if policy_env_type(args):
        return {"type": policy_env_type(args)}, resumed
    return dict(DEFAULT_ENV), resumed


@parser.wrap()
def train_cli(cfg: TrainPPOConfig) -> None:
    if cfg.resume:
        cfg = resume_config(cfg, sys.argv[1:])
    cfg.validate()
    train(cfg)


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    logging.getLogger("lerobot_grasp").setLevel(logging.INFO)
    run_cli("lerobot-grasp-train", train_cli, errors=(FileExistsError,), default_env=default_env)


if __name__ == "__main__":
    main()
