"""``lerobot-grasp-record``: rollouts of any policy as a LeRobotDataset v3 (crash-safe, resumable).

    lerobot-grasp-record --policy.type=grasp_expert --env.type=grasp_cube --env.obs_type=pixels_state \\
        --num_episodes=20 --num_envs=10 --dataset.repo_id=me/grasp_cube_expert --dataset.root=outputs/ds
    lerobot-grasp-record --policy.type=grasp_expert --env.obs_type=pixels --stop_after_success_s=1 ...
                                                    # camera-only demos (the expert reads the privileged
                                                    # state; the dataset has cameras + proprioception)
    lerobot-grasp-record --policy.path=policies/grasp_cube_ppo --env.action_mode=ee_delta_pos_yaw ...
    lerobot-grasp-record ... --resume=true          # continue an interrupted recording
    lerobot-grasp-record ... --push_to_hub=true     # then upload it (HF_ENDPOINT / HF_TOKEN)

Episodes run in rounds of ``--num_envs`` and are committed atomically after each round: killing the
recorder at any moment leaves a loadable dataset holding every committed episode.
"""


import logging
from dataclasses import dataclass, field
from pathlib import Path

from lerobot.configs import parser
from lerobot.configs.policies import PreTrainedConfig
from lerobot.envs.configs import EnvConfig

import lerobot_grasp.plugin  # noqa: F401  (registers env and policy types)
from lerobot_grasp.envs.configs import GraspCubeEnv
from lerobot_grasp.scripts import default_env, run_cli


@dataclass
class DatasetRecordConfig:
    repo_id: str = "local/grasp_cube_rollouts"
    #: Local folder of the dataset (default: ``outputs/datasets/<repo_id>``).
    root: Path | None = None
    #: Store camera streams as video (``env.obs_type=pixels_state`` / ``pixels``); false: PNG images in parquet.
    video: bool = True
    private: bool = False
    image_writer_threads: int = 4


@dataclass
class RecordConfig:
    env: EnvConfig = field(default_factory=GraspCubeEnv)
    policy: PreTrainedConfig | None = None
    dataset: DatasetRecordConfig = field(default_factory=DatasetRecordConfig)
    num_episodes: int = 10
    num_envs: int = 8
    seed: int = 0
    #: Curriculum level of each episode, cycled; default: ``env.curriculum_level`` for all.
    levels: list[int] | None = None
    resume: bool = False
    push_to_hub: bool = False
    num_threads: int | None = None
    progress_bar: bool = True
    #: End each episode this long [s] after its first success (default: play it to its time limit).
    stop_after_success_s: float | None = None

    def validate(self) -> None:
        path = parser.get_path_arg("policy")
        if path:
            from lerobot_grasp.datasets.hub import resolve_pretrained

            local = resolve_pretrained(path)
            self.policy = PreTrainedConfig.from_pretrained(str(local), cli_overrides=parser.get_cli_overrides("policy") or [])
            self.policy.pretrained_path = Path(local)
        if self.policy is None:
            raise ValueError("give --policy.path=DIR|REPO_ID (a pretrained policy) or --policy.type=TYPE (e.g. grasp_expert)")
        if self.num_episodes < 1:
            raise ValueError(f"num_episodes must be >= 1, got {self.num_episodes}")
        if self.num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {self.num_envs}")
        if self.stop_after_success_s is not None and self.stop_after_success_s < 0:
            raise ValueError(f"stop_after_success_s must be >= 0 seconds, got {self.stop_after_success_s}")
        if "/" not in self.dataset.repo_id or self.dataset.repo_id.count("/") != 1:
            raise ValueError(f"dataset.repo_id must look like 'user/name', got {self.dataset.repo_id!r}")
        if self.levels:
            from lerobot_grasp.envs.tasks.base import check_level

            for lv in self.levels:
                check_level(lv, self.env.NUM_LEVELS)
        if self.dataset.root is None:
            self.dataset.root = Path("outputs/datasets") / self.dataset.repo_id
        self.num_envs = min(self.num_envs, self.num_episodes)

    @classmethod
    def __get_path_fields__(cls) -> list[str]:
        return ["policy"]


def make_runner(policy_cfg, env_cfg):
    """A :class:`LeRobotPolicyRunner` for ``policy_cfg``, checked against the env's features."""
    from lerobot.envs.utils import env_to_policy_features

    from lerobot_grasp.datasets.features import check_policy_matches_env
    from lerobot_grasp.eval.evaluate import LeRobotPolicyRunner

    if policy_cfg.pretrained_path:
        check_policy_matches_env(policy_cfg, env_to_policy_features(env_cfg))
        return LeRobotPolicyRunner.from_pretrained(policy_cfg.pretrained_path, env_cfg, device=policy_cfg.device)
    return LeRobotPolicyRunner.from_type(policy_cfg.type, env_cfg, device=policy_cfg.device or "cpu")


def policy_env_config(policy_cfg, env_cfg):
    """The env config the policy is built and checked against.  With ``obs_type=pixels`` a policy
    that reads the object state (a scripted expert, a state teacher) gets the state observation --
    the recorder hands it the env's privileged state -- while the dataset keeps cameras + proprioception."""
    import dataclasses

    from lerobot.utils.constants import OBS_ENV_STATE

    from lerobot_grasp.policies.common import ScriptedExpertConfigMixin

    reads_object = isinstance(policy_cfg, ScriptedExpertConfigMixin) or OBS_ENV_STATE in (policy_cfg.input_features or {})
    if env_cfg.obs_type == "pixels" and reads_object:
        return dataclasses.replace(env_cfg, obs_type="state")
    return env_cfg


def record(cfg: RecordConfig) -> dict:
    from lerobot_grasp.datasets.cards import command_line
    from lerobot_grasp.datasets.recorder import Recorder, RecordSettings

    runner = make_runner(cfg.policy, policy_env_config(cfg.policy, cfg.env))
    policy_name = str(cfg.policy.pretrained_path) if cfg.policy.pretrained_path else f"policy.type={cfg.policy.type}"
    settings = RecordSettings(
        repo_id=cfg.dataset.repo_id, root=Path(cfg.dataset.root), num_episodes=cfg.num_episodes,
        num_envs=cfg.num_envs, seed=cfg.seed, levels=cfg.levels, use_videos=cfg.dataset.video,
        resume=cfg.resume, image_writer_threads=cfg.dataset.image_writer_threads,
        stop_after_success_s=cfg.stop_after_success_s,
        provenance={"policy": policy_name, "policy_type": cfg.policy.type, "command": command_line()},
    )
    env = cfg.env.make_batched(cfg.num_envs, num_threads=cfg.num_threads)
    try:
        summary = Recorder(env, runner, settings, env_cfg=cfg.env).run(progress=cfg.progress_bar)
    finally:
        env.close()
    if cfg.push_to_hub:
        from lerobot_grasp.datasets.hub import push_dataset

        summary["hub_url"] = push_dataset(cfg.dataset.repo_id, Path(cfg.dataset.root), private=cfg.dataset.private)
    return summary


@parser.wrap()
def record_cli(cfg: RecordConfig) -> dict:
    cfg.validate()
    summary = record(cfg)
    print(
        f"dataset {cfg.dataset.repo_id} at {summary['root']}: {summary['episodes']} episodes, "
        f"success {summary['successes']}/{summary['episodes']}"
        + (f"; pushed to {summary['hub_url']}" if "hub_url" in summary else "")
    )
    return summary


def main() -> None:
    logging.basicConfig(level=logging.WARNING)
    run_cli("lerobot-grasp-record", record_cli, errors=(FileExistsError, RuntimeError), default_env=default_env)


if __name__ == "__main__":
    main()
