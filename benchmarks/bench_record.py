"""Recording throughput of lerobot-grasp-record: frames/s state-only and with two cameras.

    python benchmarks/bench_record.py                                   # 32 episodes, 16 envs, 128x128
    python benchmarks/bench_record.py --episodes 4 --num-envs 2 --tag smoke

For each mode the scripted expert (a cheap policy, so the figure is the recorder's) records
``--episodes`` GraspCube episodes (125 frames each) into a fresh LeRobotDataset through the same
code as the CLI; the breakdown separates rollout (physics + policy + rendering) from writing
(parquet, PNG staging, video encoding, atomic commit).  JSON to docs/results/bench_record_<tag>.json
(or ``--json``).
"""

import os
import platform
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from _common import parser, write_json  # noqa: E402

import lerobot_grasp.plugin  # noqa: E402,F401
from lerobot_grasp.datasets.recorder import Recorder, RecordSettings  # noqa: E402
from lerobot_grasp.envs.configs import GraspCubeEnv  # noqa: E402
from lerobot_grasp.eval.evaluate import LeRobotPolicyRunner  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


class TimedRecorder(Recorder):
    """The recorder with its two phases timed."""

    rollout_s = 0.0
    write_s = 0.0

    def _rollout(self, first_episode):
        t = time.perf_counter()
        out = super()._rollout(first_episode)
        self.rollout_s += time.perf_counter() - t
        return out

    def _write_round(self, *args):
        t = time.perf_counter()
        super()._write_round(*args)
        self.write_s += time.perf_counter() - t


def bench(mode: str, episodes: int, num_envs: int, size: int, workdir: Path) -> dict:
    env_cfg = GraspCubeEnv(obs_type="pixels_state" if mode == "cameras" else "state", image_size=size,
                           curriculum_level=2)
    runner = LeRobotPolicyRunner.from_type("grasp_expert", env_cfg)
    env = env_cfg.make_batched(num_envs)
    settings = RecordSettings(repo_id="bench/record", root=workdir / mode, num_episodes=episodes, num_envs=num_envs)
    rec = TimedRecorder(env, runner, settings, env_cfg=env_cfg)
    t = time.perf_counter()
    summary = rec.run(progress=False)
    wall = time.perf_counter() - t
    env.close()
    frames = episodes * env_cfg.episode_length
    size_mb = sum(p.stat().st_size for p in (workdir / mode).rglob("*") if p.is_file()) / 1e6
    return {
        "mode": mode, "image_size": size if mode == "cameras" else None, "episodes": summary["episodes"],
        "num_envs": num_envs, "frames": frames, "wall_s": round(wall, 2), "frames_per_s": round(frames / wall, 1),
        "rollout_s": round(rec.rollout_s, 2), "write_s": round(rec.write_s, 2),
        "rollout_frames_per_s": round(frames / rec.rollout_s, 1), "dataset_mb": round(size_mb, 2),
    }


def main() -> None:
    p = parser(__doc__)
    p.add_argument("--episodes", type=int, default=32)
    p.add_argument("--num-envs", type=int, default=16)
    p.add_argument("--size", type=int, default=128)
    p.add_argument("--modes", nargs="+", default=["state", "cameras"], choices=["state", "cameras"])
    p.add_argument("--tag", default=f"{os.cpu_count()}core")
    args = p.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for mode in args.modes:
            rows.append(bench(mode, args.episodes, args.num_envs, args.size, Path(tmp)))
            r = rows[-1]
            print(f"{mode:8s} {r['frames_per_s']:8.1f} frames/s  (rollout {r['rollout_frames_per_s']:.0f} frames/s, "
                  f"write {r['write_s']:.1f} s of {r['wall_s']:.1f} s, {r['dataset_mb']} MB)")
    out = args.json or REPO / "docs" / "results" / f"bench_record_{args.tag}.json"
    write_json(out, {"machine": {"cpus": os.cpu_count(), "platform": platform.platform()},
                     "args": vars(args), "results": rows})
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
