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
import sys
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
from lerobot_grasp.policies.grasp_ppo.configuration_grasp_ppo import GraspPPOConfig
from lerobot_grasp.rl.config import RunnerConfig

log = logging.getLogger("lerobot_grasp.train")


#: The env of TrainPPOConfig (also what ``--env.*`` flags without ``--env.type`` refer to).
DEFAULT_ENV = {"type": "grasp_cube", "action_mode": "ee_delta_pos_yaw"}


@dataclass
class TrainPPOConfig(RunnerConfig):
    """The command line: the runner's settings (``rl.config.RunnerConfig``: ``--num_envs``,
    ``--max_iterations``, ``--eval_freq``, ``--curriculum.*``, ``--expert``, ``--bc_coef``, ...) plus
    what builds the run (env, policy, output dir, resume, threads, distributed backend)."""

    env: EnvConfig = field(default_factory=lambda: GraspCubeEnv(action_mode=DEFAULT_ENV["action_mode"]))
    policy: GraspPPOConfig = field(default_factory=GraspPPOConfig)
    output_dir: Path | None = None
    resume: bool = False
    num_threads: int | None = None
    #: torch.distributed backend under torchrun: None = NCCL for a CUDA policy, gloo for CPU.
    dist_backend: str | None = None

    def validate(self) -> None:
        policy_path = parser.get_path_arg("policy")
        if policy_path:
            overrides = parser.get_cli_overrides("policy") or []
            self.policy = PreTrainedConfig.from_pretrained(policy_path, cli_overrides=overrides)
            self.policy.pretrained_path = Path(policy_path)
        if not isinstance(self.policy, GraspPPOConfig):
            raise ValueError(f"lerobot-grasp-train trains policy.type=grasp_ppo, got {self.policy.type!r}")
        super().validate()
        checks = [
            (self.dist_backend in (None, "nccl", "gloo"), f"dist_backend must be nccl or gloo, got {self.dist_backend!r}"),
            (self.num_envs * self.policy.num_steps_per_env >= self.policy.num_mini_batches,
             "num_envs * policy.num_steps_per_env must be >= policy.num_mini_batches"),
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
    env = cfg.env.make_batched(cfg.num_envs, autoreset=True, num_threads=cfg.num_threads)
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
    eval_env = None
    if dist_info.is_main and cfg.eval_freq:
        eval_env = cfg.env.make_batched(cfg.eval_episodes, evaluation=True, num_threads=cfg.num_threads)
    return PPORunner(cfg, env, policy, eval_env=eval_env, dist_info=dist_info)


def portable_config(policy_cfg: PreTrainedConfig) -> PreTrainedConfig:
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
    """Run PPO (``PPORunner.learn``); returns the path of the last checkpoint.

    ``checkpoints/last`` is the newest checkpoint (what ``--resume`` continues); ``checkpoints/best``
    the one with the best in-training evaluation at the last curriculum level (what the main job
    evaluates and what we ship: a policy can collapse after its best evaluation).
    """
    from lerobot_grasp.policies.grasp_ppo.processor_grasp_ppo import make_grasp_ppo_pre_post_processors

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
    processors = make_grasp_ppo_pre_post_processors(portable_config(runner.policy.config))
    runner.learn(out, _train_config_json(cfg), processors)
    if runner.dist.is_main and cfg.policy.push_to_hub:  # --policy.push_to_hub=true --policy.repo_id=user/name
        from lerobot_grasp.datasets.hub import policy_card, push_policy
        from lerobot_grasp.datasets.cards import command_line

        pretrained = (out / "checkpoints" / "last" / "pretrained_model").resolve()
        card = policy_card(pretrained, cfg.policy.repo_id, command=command_line())
        log.info("pushed to %s", push_policy(pretrained, cfg.policy.repo_id, private=bool(cfg.policy.private), card=card))
    return out / "checkpoints" / "last"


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
