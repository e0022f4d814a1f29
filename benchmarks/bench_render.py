"""Batched camera rendering for recording: images/s of ``render_cameras`` (all envs or a subset).

    python benchmarks/bench_render.py [--num-envs 16] [--size 128] [--repeats 5] [--json OUT]

Both render qualities of the engine in the same run: ``full`` (the model's visual settings: 4x
multisampling, the table's mirror pass; what ``render()`` videos use) and ``fast`` (what camera
observations use since issue 17: no multisampling, no reflections; shadows and lights kept).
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
    print("| image size | envs rendered | cameras | quality | images/s (median) | mean pixel difference fast vs full |")
    print("|---|---|---|---|---|---|")
    cams = ("front", "wrist")
    for size in args.size:
        for ids in (None, [0, 1, 2, 3]):
            sel = np.arange(args.num_envs) if ids is None else np.asarray(ids)
            imgs = {}
            for fast in (False, True):
                imgs[fast] = env.sim.render_cameras(sel, cams, size, size, fast=fast)
                runs = []
                for _ in range(args.repeats):
                    t0 = time.perf_counter()
                    env.sim.render_cameras(sel, cams, size, size, fast=fast)
                    runs.append(2 * len(sel) / (time.perf_counter() - t0))
                diff = (float(np.mean([np.abs(imgs[True][c].astype(int) - imgs[False][c]).mean() for c in cams]))
                        if fast else 0.0)
                q = "fast" if fast else "full"
                print(f"| {size}x{size} | {len(sel)} | front + wrist | {q} | {statistics.median(runs):.0f} | {diff:.2f} |")
                rows.append({"image_size": size, "envs_rendered": len(sel), "cameras": list(cams), "quality": q,
                             "images_per_s_median": statistics.median(runs), "runs": runs,
                             "mean_abs_pixel_diff_vs_full": diff})
    env.step(np.zeros((args.num_envs, 8)))
    env.close()
    write_json(args.json, {"num_envs": args.num_envs, "rows": rows})


if __name__ == "__main__":
    main()
