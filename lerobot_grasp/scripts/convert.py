"""``lerobot-grasp-convert``: a ROS 2 recording (MCAP / rosbag2) -> LeRobotDataset (sim feature names).

    lerobot-grasp-convert --input=run.mcap --adapter.config=configs/deploy_panda_ros2.yaml \\
        --repo_id=local/panda_real --root=datasets/panda_real --fps=25
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field

import draccus

from lerobot_grasp.scripts import run_cli


@dataclass
class AdapterArgs:
    config: str = "configs/deploy_panda_ros2.yaml"


@dataclass
class ConvertConfig:
    input: str = ""
    adapter: AdapterArgs = field(default_factory=AdapterArgs)
    repo_id: str = "local/panda_ros2"
    root: str = ""
    fps: int = 25
    action_mode: str = "joint_pos"
    task: str = "Grasp the red cube and lift it."
    episode_gap_s: float = 1.0
    image_size: int = 128
    strict: bool = False


def convert_cli() -> None:
    cfg = draccus.parse(config_class=ConvertConfig)
    if not cfg.input or not cfg.root:
        raise SystemExit("give --input=FILE.mcap (or a bag folder / .db3) and --root=OUTPUT_DIR")
    from lerobot_grasp.deploy.config import AdapterConfig
    from lerobot_grasp.deploy.convert import ConvertOptions, convert

    opts = ConvertOptions(fps=cfg.fps, action_mode=cfg.action_mode, task=cfg.task, episode_gap_s=cfg.episode_gap_s,
                          image_size=(cfg.image_size, cfg.image_size), strict=cfg.strict)
    print(json.dumps(convert(cfg.input, AdapterConfig.from_yaml(cfg.adapter.config), cfg.repo_id, cfg.root, opts), indent=2))


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    run_cli("lerobot-grasp-convert", convert_cli)


if __name__ == "__main__":
    main()
