"""``lerobot-grasp-distill``: a camera-only student distilled from the state PPO teacher (DAgger).

    lerobot-grasp-distill --output_dir=outputs/distill/run1                 # defaults: grasp_cube, 64 px
    lerobot-grasp-distill --output_dir=outputs/distill/run1 --resume=true   # continue exactly
    lerobot-grasp-distill --iterations=80 --num_envs=32 --max_minutes=90 --output_dir=...
    lerobot-eval --policy.path=outputs/distill/run1/checkpoints/last/pretrained_model \\
        --env.type=grasp_cube --env.curriculum_level=3 --eval.n_episodes=100

The student (``--policy.type=grasp_vision``: a CNN over both cameras + proprioception) reads
``obs_type=pixels`` observations only; the teacher (``--teacher_path``, the shipped
``policies/grasp_cube_ppo`` by default) reads the env's privileged state. Writes
``checkpoints/<iteration>/{pretrained_model,training_state}`` (``last`` -> the newest),
``data/<iteration>.npz`` (the aggregated DAgger frames), ``history.json`` and
``learning_curve.png``.
"""


import json
import logging
import os
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import draccus
import torch
from lerobot.configs import parser
from lerobot.configs.policies import PreTrainedConfig
from lerobot.envs.configs import EnvConfig

import lerobot_grasp.plugin  # noqa: F401  (registers env and policy types)
from lerobot_grasp.envs.configs import GraspCubeEnv
from lerobot_grasp.policies.grasp_vision.configuration_grasp_vision import GraspVisionConfig
from lerobot_grasp.rl.distill import DistillSettings
from lerobot_grasp.scripts import arg_value, is_true, run_cli

log = logging.getLogger("lerobot_grasp.distill")

DEFAULT_ENV = {"type": "grasp_cube", "obs_type": "pixels", "image_size": "64", "action_mode": "ee_delta_pos_yaw",
               "visual_randomization": "train"}


def _default_env() -> GraspCubeEnv:
    return GraspCubeEnv(obs_type="pixels", image_size=64, action_mode="ee_delta_pos_yaw", visual_randomization="train")


@dataclass
class DistillConfig(DistillSettings):
    """DAgger's settings (``--num_envs``, ``--iterations``, ``--updates_per_iter``, ``--batch_size``,
    ``--buffer_size``, ``--beta_decay_iters``, ``--beta_min``, ``--levels``, ``--seed``) plus what
    builds the run."""

    env: EnvConfig = field(default_factory=_default_env)
    policy: GraspVisionConfig = field(default_factory=lambda: GraspVisionConfig(device="cpu"))
    #: The state policy that labels actions (a pretrained dir or a Hub repo id; grasp_ppo).
    teacher_path: str = "policies/grasp_cube_ppo"
    output_dir: Path | None = None
    resume: bool = False
    num_threads: int | None = None
    #: Stop (with a checkpoint; ``--resume=true`` continues) after this many minutes.
    max_minutes: float | None = None
    #: Checkpoint every this many iterations (and at the end).
    save_freq: int = 5

    def validate(self) -> None:
        policy_path = parser.get_path_arg("policy")
        if policy_path:
            self.policy = PreTrainedConfig.from_pretrained(policy_path, cli_overrides=parser.get_cli_overrides("policy") or [])
            self.policy.pretrained_path = Path(policy_path)
        if not isinstance(self.policy, GraspVisionConfig):
            raise ValueError(f"lerobot-grasp-distill trains policy.type=grasp_vision, got {self.policy.type!r}")
        if getattr(self.env, "obs_type", None) != "pixels":
            raise ValueError(f"the student reads cameras + proprioception only: pass --env.obs_type=pixels "
                             f"(got {getattr(self.env, 'obs_type', None)!r})")
        if self.env.vectorization != "batched":
            raise ValueError("lerobot-grasp-distill needs env.vectorization=batched")
        super().validate(self.env.NUM_LEVELS)
        if self.save_freq < 1:
            raise ValueError("distill: save_freq must be >= 1")
        if self.max_minutes is not None and self.max_minutes <= 0:
            raise ValueError("distill: max_minutes must be > 0")
        if self.output_dir is None:
            if self.resume:
                raise ValueError("--resume=true needs --output_dir=<the run to resume>")
            import datetime as dt

            self.output_dir = Path("outputs/distill") / dt.datetime.now().strftime("%Y-%m-%d/%H-%M-%S")

    @classmethod
    def __get_path_fields__(cls) -> list[str]:
        return ["policy"]


def load_teacher(path: str, env_cfg: EnvConfig):
    from lerobot_grasp.policies.grasp_ppo.modeling_grasp_ppo import GraspPPOPolicy

    try:
        teacher = GraspPPOPolicy.from_pretrained(path)
    except Exception as exc:  # noqa: BLE001
        raise ValueError(f"--teacher_path={path}: cannot load a grasp_ppo policy ({exc})") from exc
    want = teacher.config.action_feature.shape
    from lerobot.envs.utils import env_to_policy_features

    have = env_to_policy_features(env_cfg)["action"].shape
    if tuple(want) != tuple(have):
        raise ValueError(f"the teacher {path} acts in {tuple(want)} but env.action_mode={env_cfg.action_mode!r} has "
                         f"actions {tuple(have)}; pass the --env.action_mode the teacher was trained with")
    return teacher.eval()


def save_checkpoint(out: Path, loop, student, cfg: DistillConfig) -> Path:
    """``checkpoints/<iteration>`` written under a temporary name, renamed, then ``last`` swapped."""
    from lerobot_grasp.policies.grasp_vision.processor_grasp_vision import make_grasp_vision_pre_post_processors
    from lerobot_grasp.scripts.train import portable_config

    ckpts = out / "checkpoints"
    name = f"{loop.iteration:06d}"
    tmp, final = ckpts / f".tmp_{name}", ckpts / name
    if tmp.exists():
        shutil.rmtree(tmp)
    pm = tmp / "pretrained_model"
    student.save_pretrained(pm)
    for proc in make_grasp_vision_pre_post_processors(portable_config(student.config)):
        proc.save_pretrained(pm)
    (pm / "distill_config.json").write_text(json.dumps(draccus.encode(cfg), indent=2, default=str))
    loop.save(tmp / "training_state")
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    from lerobot_grasp.rl.runner import point_link

    point_link(ckpts, "last", name)
    (out / "history.json").write_text(json.dumps(loop.history, indent=1))
    from lerobot_grasp.rl.plots import plot_distill_curve

    plot_distill_curve(loop.history, out / "learning_curve.png")
    return final


def distill(cfg: DistillConfig) -> Path:
    """Run DAgger; returns the last checkpoint's directory."""
    from lerobot.policies.factory import make_policy
    from tqdm.auto import tqdm

    from lerobot_grasp.policies.grasp_vision.modeling_grasp_vision import GraspVisionPolicy
    from lerobot_grasp.rl.distill import DAgger

    out = Path(cfg.output_dir)
    last = out / "checkpoints" / "last"
    if not cfg.resume and last.exists():
        raise FileExistsError(f"{out} already holds a run; pass --resume=true to continue it or a new --output_dir")
    if cfg.resume and not last.exists():
        raise FileNotFoundError(f"--resume=true but {last} does not exist")
    if cfg.num_threads:
        torch.set_num_threads(cfg.num_threads)
    torch.manual_seed(cfg.seed)
    teacher = load_teacher(cfg.teacher_path, cfg.env)
    if cfg.resume:
        student = GraspVisionPolicy.from_pretrained(last.resolve() / "pretrained_model")
    else:
        student = make_policy(cfg.policy, env_cfg=cfg.env)
    student.to(cfg.policy.device)
    optimizer = torch.optim.AdamW(student.parameters(), lr=cfg.policy.learning_rate, weight_decay=0.0)
    env = cfg.env.make_batched(cfg.num_envs, autoreset=True, num_threads=cfg.num_threads)
    try:
        loop = DAgger(env, teacher, student, cfg, optimizer, data_dir=out / "data")
        if cfg.resume:
            loop.load(last.resolve() / "training_state")
            log.info("resumed from %s at iteration %d", last.resolve(), loop.iteration)
        t0 = time.monotonic()
        bar = tqdm(total=cfg.iterations, initial=loop.iteration, desc="distill", unit="it")
        reason = "iterations"
        while loop.iteration < cfg.iterations:
            row = loop.iterate()
            bar.update(1)
            succ = row["student_success"]
            bar.set_postfix(loss=f"{row['loss']:.4f}", beta=f"{row['beta']:.2f}",
                            student=f"{succ:.2f}" if succ is not None else "-", frames=row["frames"])
            log.info("it %d  beta %.2f  loss %.5f  student success %s  frames %d  (%.0f s collect, %.0f s fit)",
                     row["iteration"], row["beta"], row["loss"], "-" if succ is None else f"{succ:.3f}",
                     row["frames"], row["collect_s"], row["fit_s"])
            timed_out = cfg.max_minutes is not None and time.monotonic() - t0 > 60 * cfg.max_minutes
            if loop.iteration % cfg.save_freq == 0 or loop.iteration == cfg.iterations or timed_out:
                save_checkpoint(out, loop, student, cfg)
            if timed_out:
                reason = f"max_minutes={cfg.max_minutes}"
                break
        bar.close()
    finally:
        env.close()
    log.info("stopped (%s) at iteration %d; student: %s", reason, loop.iteration, last / "pretrained_model")
    return last


def resume_config(argv: list[str]) -> DistillConfig:
    """The saved config of the run in ``--output_dir``, with this command line's flags on top."""
    output_dir = arg_value(argv, "output_dir")
    if output_dir is None:
        raise ValueError("--resume=true needs --output_dir=<the run to resume>")
    saved = Path(output_dir) / "checkpoints" / "last" / "pretrained_model" / "distill_config.json"
    if not saved.exists():
        raise FileNotFoundError(f"--resume=true but {saved} does not exist (no checkpoint in {output_dir})")
    args = [a for a in argv if not a.startswith("--config_path")]
    return draccus.parse(config_class=DistillConfig, config_path=str(saved), args=args)


def default_env(args: list[str]) -> tuple[dict[str, str], list[Path]]:
    output_dir = arg_value(args, "output_dir")
    resumed = [Path(output_dir) / "checkpoints" / "last" / "pretrained_model" / "distill_config.json"] \
        if output_dir and is_true(arg_value(args, "resume")) else []
    return dict(DEFAULT_ENV), resumed


@parser.wrap()
def distill_cli(cfg: DistillConfig) -> None:
    if cfg.resume:
        cfg = resume_config(sys.argv[1:])
    cfg.validate()
    distill(cfg)


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    logging.getLogger("lerobot_grasp").setLevel(logging.INFO)
    run_cli("lerobot-grasp-distill", distill_cli, errors=(FileExistsError,), default_env=default_env)


if __name__ == "__main__":
    main()
