"""Batched camera rendering for recording: frames/s of ``render_cameras`` (all envs or a subset).

    python benchmarks/bench_render.py [--num-envs 16] [--size 128] [--repeats 5] [--json OUT]
"""

import os
import statistics
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
from _common import parser, write_json  # noqa: E402

from lerobot_grasp.envs.tasks.grasp_cube import GraspCubeConfig, GraspCubeTask  # noqa: E402
from lerobot_grasp.envs.vector_env import ManipulationVectorEnv  # noqa: E402


def main() -> None:
    p = parser(__doc__, repeats=5)
    p.add_argument("--num-envs", type=int, default=16)
    p.add_argument("--size", type=int, nargs="+", default=[128, 256])
    args = p.parse_args()
    rows = []
    env = ManipulationVectorEnv(GraspCubeTask, GraspCubeConfig(curriculum_level=3), num_envs=args.num_envs)
    env.reset(seed=0)
    print("| image size | envs rendered | cameras | frames/s (median) |")
    print("|---|---|---|---|")
    for size in args.size:
        for ids in (None, [0, 1, 2, 3]):
            n = args.num_envs if ids is None else len(ids)
            env.render_cameras(env_ids=ids, size=(size, size))
            runs = []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                env.render_cameras(env_ids=ids, size=(size, size))
                runs.append(2 * n / (time.perf_counter() - t0))
            print(f"| {size}x{size} | {n} | front + wrist | {statistics.median(runs):.0f} |")
            rows.append({"image_size": size, "envs_rendered": n, "cameras": ["front", "wrist"],
                         "frames_per_s_median": statistics.median(runs), "runs": runs})
    env.step(np.zeros((args.num_envs, 8)))
    env.close()
    write_json(args.json, {"num_envs": args.num_envs, "rows": rows})


if __name__ == "__main__":
    main()
