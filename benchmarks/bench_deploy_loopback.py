"""Closed-loop rehearsal over the real wire protocol: policy in sim vs policy driving the sim bridge.

One command:

    .venv/bin/python benchmarks/bench_deploy_loopback.py --episodes=50 --out=docs/results/deploy_loopback.json

1. In-sim success of the policy on GraspCube level 3 over seeds ``seed .. seed+episodes-1``
   (the env, deterministic actions).
2. The same seeds through ROS 2 over DDS on loopback: ``lerobot-grasp-sim-bridge`` (MuJoCo as the
   robot, real time, 50 Hz JointState + PoseStamped) and ``lerobot-grasp-deploy --source=dds``
   (the exported policy, 50 Hz loop, safety layer), two processes.
3. Reports success of both, their ratio (target >= 0.9), the runner's obs-to-command latency
   p50/p99 (receipt of the joint state to the commands handed to DDS; target p99 <= 2 ms) and
   the bridge's state-publish-to-command round trip.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import parser, write_json

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def in_sim_success(policy_dir: Path, seed: int, episodes: int, level: int) -> list[bool]:
    import torch

    from lerobot_grasp.deploy.export import load_policy
    from lerobot_grasp.envs.tasks.grasp_cube import GraspCubeConfig, GraspCubeTask
    from lerobot_grasp.envs.vector_env import ManipulationVectorEnv

    policy, env_info = load_policy(policy_dir)
    cfg = GraspCubeConfig(action_mode=env_info["action_mode"], curriculum_level=level)
    env = ManipulationVectorEnv(GraspCubeTask, cfg, num_envs=episodes, render_mode=None, autoreset=False)
    obs, _ = env.reset(seed=seed)  # env i replays a single env seeded seed + i
    success = np.zeros(episodes, dtype=bool)
    for _ in range(cfg.max_episode_steps):
        batch = {k: torch.as_tensor(obs[o], dtype=torch.float32) for k, o in
                 (("observation.state", "agent_pos"), ("observation.environment_state", "environment_state"))}
        obs, _r, term, _t, info = env.step(policy.select_action(batch).numpy())
        success |= info["is_success"]
        if term.all():
            break
    env.close()
    return success.tolist()


def rehearsal(export_dir: Path, seed: int, episodes: int, level: int, backend: str, rate_hz: float, mode: str,
              adapter_config: Path, workdir: Path, domain: int | None = None) -> tuple[dict, dict]:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain if domain is not None else random.randint(100, 230)))
    bridge_out, runner_out = workdir / "bridge.json", workdir / "runner.json"
    bridge = subprocess.Popen(
        [str(BIN / "lerobot-grasp-sim-bridge"), f"--adapter_config={adapter_config}", f"--episodes={episodes}",
         f"--seed={seed}", f"--curriculum_level={level}", f"--rate_hz={rate_hz}", "--loopback=true", f"--out={bridge_out}"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    runner = subprocess.Popen(
        [str(BIN / "lerobot-grasp-deploy"), f"--policy.path={export_dir}", f"--policy.backend={backend}",
         f"--adapter.config={adapter_config}", "--source=dds", "--loopback=true", f"--rate_hz={rate_hz}", f"--mode={mode}",
         "--episode_topic=/lerobot_grasp/episode", f"--max_episodes={episodes}", f"--stats_out={runner_out}",
         "--topic_wait_s=120"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    timeout = 120 + episodes * 10
    try:
        b_log, _ = bridge.communicate(timeout=timeout)
        r_log, _ = runner.communicate(timeout=30)
    finally:
        for p in (bridge, runner):
            if p.poll() is None:
                p.kill()
    if bridge.returncode != 0 or runner.returncode != 0:
        raise RuntimeError(f"rehearsal failed:\n--- bridge ---\n{b_log[-3000:]}\n--- runner ---\n{r_log[-3000:]}")
    return json.loads(bridge_out.read_text()), json.loads(runner_out.read_text())


def main() -> None:
    ap = parser(None, json=False, seed=1000, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", default=str(ROOT / "policies" / "grasp_cube_ppo"))
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--level", type=int, default=3)
    ap.add_argument("--backend", default="onnx", choices=["onnx", "torchscript"])
    ap.add_argument("--rate_hz", type=float, default=50.0)
    ap.add_argument("--mode", default="hold", choices=["hold", "interpolate"])
    ap.add_argument("--adapter_config", default=str(ROOT / "configs" / "deploy_panda_ros2.yaml"))
    ap.add_argument("--out", default=str(ROOT / "docs" / "results" / "deploy_loopback.json"))
    args = ap.parse_args()

    from lerobot_grasp.deploy.export import export_policy

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        export_policy(args.policy, tmp / "export")
        t0 = time.time()
        sim = in_sim_success(Path(args.policy), args.seed, args.episodes, args.level)
        bridge, runner = rehearsal(tmp / "export", args.seed, args.episodes, args.level, args.backend, args.rate_hz,
                                   args.mode, Path(args.adapter_config), tmp)
    sim_rate = float(np.mean(sim))
    out = {
        "episodes": args.episodes, "seeds": [args.seed, args.seed + args.episodes - 1], "curriculum_level": args.level,
        "backend": args.backend, "rate_hz": args.rate_hz, "mode": args.mode,
        "in_sim_success": sim_rate, "loopback_success": bridge["success_rate"],
        "success_ratio": bridge["success_rate"] / sim_rate if sim_rate > 0 else None,
        "per_episode_agree": float(np.mean(np.array(sim) == np.array(bridge["successes"]))),
        "runner_obs_to_command_ms": runner["latency"],
        "bridge_state_to_command_round_trip_ms": bridge["state_to_command_round_trip_ms"],
        "bridge_ticks": bridge["ticks"], "bridge_missed_ticks": bridge["missed_ticks"],
        "runner_holds": runner["holds"], "runner_errors": runner["errors"],
        "machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0]}, "wall_s": time.time() - t0,
    }
    write_json(args.out, out)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
