"""``lerobot-grasp-replay``: a recorded episode in Rerun (3D scene from the recorded states, videos, plots).

    lerobot-grasp-replay --dataset.repo_id=lerobot-grasp/grasp_cube_expert_cams \\
        --dataset.root=datasets/grasp_cube_expert_cams --episode_index=0 --output=outputs/ep0.rrd
    rerun outputs/ep0.rrd                      # view it (viewer >= the writer's version, 0.33)
    lerobot-grasp-replay --dataset.repo_id=user/name --episode_index=3   # from the Hub, opens the viewer
"""

import logging
from dataclasses import dataclass, field
from pathlib import Path

import draccus
from lerobot.configs import parser
from lerobot_grasp.scripts import run_cli


@dataclass
class ReplayDatasetConfig:
    repo_id: str = "lerobot-grasp/grasp_cube_expert_cams"
    #: Local dataset folder; without it the dataset is downloaded from the Hub by repo id.
    root: Path | None = None


@dataclass
class ReplayConfig:
    dataset: ReplayDatasetConfig = field(default_factory=ReplayDatasetConfig)
    episode_index: int = 0
    #: Write an .rrd file (headless); without it the Rerun viewer is spawned.
    output: Path | None = None


@parser.wrap()
def replay_cli(cfg: ReplayConfig) -> dict:
    from lerobot_grasp.viz.replay import replay_episode

    if cfg.dataset.root is not None and not Path(cfg.dataset.root).exists():
        raise FileNotFoundError(f"dataset.root {cfg.dataset.root} does not exist (leave it out to download "
                                f"{cfg.dataset.repo_id} from the Hub)")
    if cfg.output is not None and Path(cfg.output).suffix != ".rrd":
        raise ValueError(f"--output must name an .rrd file, got {cfg.output}")
    res = replay_episode(cfg.dataset.repo_id, cfg.dataset.root, cfg.episode_index, output=cfg.output,
                         spawn=cfg.output is None)
    where = res["output"] or "the Rerun viewer"
    scene = {"qpos": "3D scene from sim.qpos", "named_state": "3D scene rebuilt from the named states",
             None: "no 3D scene (the dataset records neither sim.qpos nor named joint/object states)"}[res["scene"]]
    print(f"episode {cfg.episode_index} of {cfg.dataset.repo_id}: {res['frames']} frames, {res['bodies']} bodies, "
          f"cameras {res['cameras']}, {scene} -> {where}")
    return res


def main() -> None:
    logging.basicConfig(level=logging.WARNING)
    run_cli("lerobot-grasp-replay", replay_cli)


if __name__ == "__main__":
    main()
