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

The robot's rate: ``--rate_hz=100`` / ``1000`` (joint states at that rate; the runner stays at
``--runner_rate_hz`` 50).  A driver restart: ``--restart_episode=K`` kills the bridge 2 s into
episode K and starts a new one 1 s later (the runner is never restarted); outcomes are read from
the episode topic, the interrupted episode replays its seed from the reset.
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
    vision = policy.name == "grasp_vision"
    if vision:  # the camera student: its pixels env (no visual randomisation: the bridge renders the nominal scene)
        from lerobot_grasp.envs.configs import GraspCubeEnv

        env = GraspCubeEnv(obs_type="pixels", image_size=int(env_info["image_size"]), action_mode=env_info["action_mode"],
                           curriculum_level=level).make_batched(episodes, autoreset=False)
        max_steps = env._max_episode_steps
    else:
        cfg = GraspCubeConfig(action_mode=env_info["action_mode"], curriculum_level=level)
        env = ManipulationVectorEnv(GraspCubeTask, cfg, num_envs=episodes, render_mode=None, autoreset=False)
        max_steps = cfg.max_episode_steps
    obs, _ = env.reset(seed=seed)  # env i replays a single env seeded seed + i
    success = np.zeros(episodes, dtype=bool)
    from lerobot_grasp.deploy.export import vision_reference_action

    for _ in range(max_steps):
        if vision:
            action = vision_reference_action(policy, [obs["pixels"]["front"], obs["pixels"]["wrist"], obs["agent_pos"]])
        else:
            batch = {k: torch.as_tensor(obs[o], dtype=torch.float32) for k, o in
                     (("observation.state", "agent_pos"), ("observation.environment_state", "environment_state"))}
            action = policy.select_action(batch).numpy()
        obs, _r, term, _t, info = env.step(action)
        success |= info["is_success"]
        if term.all():
            break
    env.close()
    return success.tolist()


class EpisodeLog:
    """Listens to the bridge's episode topic (as a third participant): per-seed outcomes and start times."""

    def __init__(self, domain: int) -> None:
        from cyclonedds.sub import DataReader

        from lerobot_grasp.deploy.bridge import EPISODE_TOPIC
        from lerobot_grasp.deploy.sources import dds_topic, is_valid_sample, participant, ros_qos

        self._valid = is_valid_sample
        self.dp = participant(domain, loopback=True)
        self.reader = DataReader(self.dp, dds_topic(self.dp, EPISODE_TOPIC, "std_msgs/msg/String"), qos=ros_qos("default"))
        self.starts: list[tuple[int, float]] = []  # (seed, monotonic time)
        self.ends: dict[int, bool] = {}

    def poll(self) -> None:
        for msg in self.reader.take(N=64):
            if not self._valid(msg):
                continue
            ev = json.loads(msg.data)
            if ev.get("event") == "start":
                self.starts.append((int(ev["seed"]), time.monotonic()))
            elif ev.get("event") == "end":
                self.ends[int(ev["seed"])] = bool(ev["success"])


def _bridge(adapter_config, episodes, seed, level, rate_hz, out, env):
    return subprocess.Popen(
        [str(BIN / "lerobot-grasp-sim-bridge"), f"--adapter_config={adapter_config}", f"--episodes={episodes}",
         f"--seed={seed}", f"--curriculum_level={level}", f"--rate_hz={rate_hz}", "--loopback=true", f"--out={out}"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def rehearsal(export_dir: Path, seed: int, episodes: int, level: int, backend: str, rate_hz: float, mode: str,
              adapter_config: Path, workdir: Path, domain: int | None = None, runner_rate_hz: float = 50.0,
              restart_episode: int | None = None, restart_after_s: float = 2.0, outage_s: float = 1.0) -> dict:
    """Bridge (the robot, ``rate_hz``) + runner (``runner_rate_hz``) over loopback DDS.

    ``restart_episode=k``: the bridge is killed (SIGKILL, a driver crash) ``restart_after_s`` into
    episode k, and a new bridge process starts ``outage_s`` later with episodes k .. end (the
    interrupted seed replayed from its reset); the runner keeps running throughout."""
    domain = domain if domain is not None else random.randint(100, 230)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    runner_out = workdir / "runner.json"
    log = EpisodeLog(domain)
    first = episodes if restart_episode is None else restart_episode + 1
    bridges = [_bridge(adapter_config, first, seed, level, rate_hz, workdir / "bridge0.json", env)]
    runner = subprocess.Popen(
        [str(BIN / "lerobot-grasp-deploy"), f"--policy.path={export_dir}", f"--policy.backend={backend}",
         f"--adapter.config={adapter_config}", "--source=dds", "--loopback=true", f"--rate_hz={runner_rate_hz}",
         f"--mode={mode}", "--episode_topic=/lerobot_grasp/episode", f"--max_episodes={episodes}",
         f"--stats_out={runner_out}", "--topic_wait_s=120"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 120 + episodes * 10
    restart = {}
    logs = []
    try:
        while bridges[-1].poll() is None:
            if time.monotonic() > deadline:
                raise RuntimeError("rehearsal timed out")
            log.poll()
            if restart_episode is not None and not restart and len(log.starts) > restart_episode:
                if time.monotonic() - log.starts[restart_episode][1] >= restart_after_s:
                    from datetime import datetime

                    bridges[0].kill()
                    kill_wall = datetime.now()
                    logs.append(bridges[0].communicate()[0])
                    t_kill = time.monotonic()
                    time.sleep(outage_s)
                    bridges.append(_bridge(adapter_config, episodes - restart_episode, seed + restart_episode, level, rate_hz,
                                           workdir / "bridge1.json", env))
                    restart = {"killed_in_episode": restart_episode, "killed_after_s": restart_after_s,
                               "outage_s": outage_s, "t_kill": t_kill, "kill_wall": kill_wall}
            time.sleep(0.02)
        logs.append(bridges[-1].communicate()[0])
        r_log, _ = runner.communicate(timeout=60)
        log.poll()
    finally:
        for p in (*bridges, runner):
            if p.poll() is None:
                p.kill()
    rc = [b.returncode for b in bridges[len(bridges) - 1:]] + [runner.returncode]
    if any(rc):
        raise RuntimeError(f"rehearsal failed (exit codes {rc}):\n--- bridge ---\n{logs[-1][-3000:]}\n--- runner ---\n{r_log[-3000:]}")
    bridge = json.loads((workdir / f"bridge{len(bridges) - 1}.json").read_text())
    runner_stats = json.loads(runner_out.read_text())
    if restart:
        # the new bridge's first episode start after the kill: how long until commands flow again
        restart.pop("t_kill")
        kill_wall = restart.pop("kill_wall")
        restart["runner_exit_code"] = runner.returncode
        lines = r_log.splitlines()
        restart["runner_publisher_log"] = [ln for ln in lines if "publisher" in ln][:6]
        restart["runner_stale_status_lines"] = sum(1 for ln in lines if "stale /joint_states" in ln)
        # the outage as the runner saw it: its "publisher left" .. "publisher is back" log lines
        from datetime import datetime

        def stamp(key):
            ln = next((ln for ln in lines if "/joint_states" in ln and key in ln), None)
            return None if ln is None else datetime.strptime(ln[:23], "%Y-%m-%d %H:%M:%S,%f")

        left, back = stamp("publisher left"), stamp("publisher is back")
        # a SIGKILLed writer is reported gone only when its DDS lease expires (Cyclone: 10 s); the
        # watchdog holds the arm long before (stale after watchdog_s)
        restart["runner_saw_publisher_left_after_kill_s"] = (left - kill_wall).total_seconds() if left else None
        restart["joint_states_back_after_kill_s"] = (back - kill_wall).total_seconds() if back else None
    return {"bridge": bridge, "runner": runner_stats, "outcomes": log.ends, "restart": restart}


def main() -> None:
    ap = parser(None, json=False, seed=1000, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", default=str(ROOT / "policies" / "grasp_cube_ppo"))
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--level", type=int, default=3)
    ap.add_argument("--backend", default="onnx", choices=["onnx", "torchscript"])
    ap.add_argument("--rate_hz", type=float, default=50.0, help="the bridge's (robot's) joint-state rate")
    ap.add_argument("--runner_rate_hz", type=float, default=50.0, help="the runner's control loop")
    ap.add_argument("--mode", default="hold", choices=["hold", "interpolate"])
    ap.add_argument("--restart_episode", type=int, default=None,
                    help="kill the bridge (SIGKILL) mid-way through this episode and start a new one")
    ap.add_argument("--restart_after_s", type=float, default=2.0)
    ap.add_argument("--outage_s", type=float, default=1.0)
    ap.add_argument("--adapter_config", default=None,
                    help="default: configs/deploy_panda_ros2.yaml, or deploy_panda_ros2_vision.yaml for a camera policy")
    ap.add_argument("--out", default=str(ROOT / "docs" / "results" / "deploy_loopback.json"))
    args = ap.parse_args()

    from lerobot_grasp.deploy.export import export_policy

    if args.adapter_config is None:
        vision = json.loads((Path(args.policy) / "config.json").read_text()).get("type") == "grasp_vision"
        args.adapter_config = str(ROOT / "configs" / ("deploy_panda_ros2_vision.yaml" if vision else "deploy_panda_ros2.yaml"))

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        export_policy(args.policy, tmp / "export")
        t0 = time.time()
        sim = in_sim_success(Path(args.policy), args.seed, args.episodes, args.level)
        r = rehearsal(tmp / "export", args.seed, args.episodes, args.level, args.backend, args.rate_hz, args.mode,
                      Path(args.adapter_config), tmp, runner_rate_hz=args.runner_rate_hz,
                      restart_episode=args.restart_episode, restart_after_s=args.restart_after_s, outage_s=args.outage_s)
    bridge, runner = r["bridge"], r["runner"]
    seeds = list(range(args.seed, args.seed + args.episodes))
    loop = [r["outcomes"].get(s_) for s_ in seeds]  # per seed, from the episode topic (both bridges)
    scored = [i for i, v in enumerate(loop) if v is not None]
    sim_rate = float(np.mean(sim))
    loop_rate = float(np.mean([loop[i] for i in scored])) if scored else float("nan")
    out = {
        "episodes": args.episodes, "seeds": [seeds[0], seeds[-1]], "curriculum_level": args.level,
        "backend": args.backend, "bridge_rate_hz": args.rate_hz, "runner_rate_hz": args.runner_rate_hz, "mode": args.mode,
        "in_sim_success": sim_rate, "loopback_success": loop_rate, "loopback_episodes_scored": len(scored),
        "success_ratio": loop_rate / sim_rate if sim_rate > 0 else None,
        "per_episode_agree": float(np.mean([sim[i] == loop[i] for i in scored])) if scored else None,
        "runner_obs_to_command_ms": runner["latency"],
        "bridge_state_to_command_round_trip_ms": bridge["state_to_command_round_trip_ms"],
        "bridge_ticks": bridge["ticks"], "bridge_missed_ticks": bridge["missed_ticks"],
        "runner_holds": runner["holds"], "runner_errors": runner["errors"], "restart": r["restart"] or None,
        "wall_s": time.time() - t0,
    }
    write_json(args.out, out)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
