"""``lerobot-grasp-sim-bridge``: GraspCube in MuJoCo as a ROS 2 robot over DDS (rehearsals).

    lerobot-grasp-sim-bridge --episodes=20 --seed=1000 --loopback=true --out=bridge.json
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass

import draccus

from lerobot_grasp.scripts import run_cli


@dataclass
class BridgeConfig:
    adapter_config: str = "configs/deploy_panda_ros2.yaml"
    action_mode: str = "ee_delta_pos_yaw"  # only the step/obs layout of the env; commands are joint targets
    curriculum_level: int = 3
    episodes: int = 10
    seed: int = 1000
    rate_hz: float = 50.0
    episode_length_s: float | None = None  # default: the task's (5 s); longer for teleoperation (lerobot-record)
    loopback: bool = False  # DDS on 127.0.0.1 only
    dds_interface: str | None = None  # DDS on this one network interface (name or address)
    wait_runner_s: float = 60.0
    #: Side of the camera images published for the adapter config's cameras (once per control step).
    camera_size: int = 64
    out: str | None = None


def bridge_cli() -> None:
    cfg = draccus.parse(config_class=BridgeConfig)
    from tqdm.auto import tqdm

    from lerobot_grasp.deploy.config import AdapterConfig
    from lerobot_grasp.deploy.bridge import SimBridge

    bridge = SimBridge(AdapterConfig.from_yaml(cfg.adapter_config), cfg.action_mode, cfg.curriculum_level,
                       cfg.rate_hz, loopback=cfg.loopback, interface=cfg.dds_interface,
                       episode_length_s=cfg.episode_length_s, camera_size=(cfg.camera_size, cfg.camera_size))
    if not bridge.wait_for_runner(cfg.wait_runner_s):
        raise SystemExit(f"no runner subscribed to the bridge's topics within {cfg.wait_runner_s} s")
    results = []
    for k in tqdm(range(cfg.episodes), desc="episodes"):
        results.append(bridge.run_episode(cfg.seed + k))
    bridge.close()
    import numpy as np

    rtt = np.concatenate([r.round_trip_ms for r in results]) if results else np.zeros(0)
    out = {
        "episodes": len(results), "seed": cfg.seed, "curriculum_level": cfg.curriculum_level, "rate_hz": cfg.rate_hz,
        "success_rate": float(np.mean([r.success for r in results])) if results else float("nan"),
        "successes": [r.success for r in results], "missed_ticks": int(sum(r.missed_ticks for r in results)),
        "ticks": int(sum(r.commands + r.missed_ticks for r in results)),
        "state_to_command_round_trip_ms": ({"p50": float(np.percentile(rtt, 50)), "p99": float(np.percentile(rtt, 99))} if rtt.size else {}),
        "bad_commands": bridge.bad_commands,
    }
    logging.info("bridge: %s", json.dumps(out))
    if cfg.out:
        with open(cfg.out + ".tmp", "w") as f:
            json.dump(out, f, indent=2)
        os.replace(cfg.out + ".tmp", cfg.out)


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    run_cli("lerobot-grasp-sim-bridge", bridge_cli)


if __name__ == "__main__":
    main()
