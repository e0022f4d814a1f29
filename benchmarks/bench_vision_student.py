"""Camera-only student (issue 17): success through LeRobot's own ``lerobot-eval`` per condition.

    python benchmarks/bench_vision_student.py                                    # policies/grasp_cube_vision
    python benchmarks/bench_vision_student.py --policy outputs/distill/run1/checkpoints/last/pretrained_model \\
        --episodes 100 --seeds 20000000 30000000 --json docs/results/vision_student.json

Each condition is one ``lerobot-eval`` subprocess (``--policy.path`` alone: the env's
``obs_type=pixels`` and image size come from the policy), 100 episodes at curriculum level 2, level
3, and level 3 under the ``heldout`` visual preset (lights, colours, camera poses and pixel noise
outside the training bands); seeds start at the held-out seed (20,000,000, never used in training:
DAgger's episodes use 1,000,000 + ...).  Success = LeRobot's ``pc_success``; the targets of the issue
are >= 90 / 85 / 80%.  ``--seeds`` repeats each condition on other episode sets (worst seed beside
the median).
"""

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import parser, write_json

REPO = Path(__file__).resolve().parents[1]
CONDITIONS = {
    "level2": ["--env.curriculum_level=2"],
    "level3": ["--env.curriculum_level=3"],
    "level3_heldout_visual": ["--env.curriculum_level=3", "--env.visual_randomization=heldout"],
}
TARGETS = {"level2": 90.0, "level3": 85.0, "level3_heldout_visual": 80.0}


def lerobot_eval(policy: str, extra: list[str], episodes: int, batch: int, seed: int) -> dict:
    exe = Path(sys.executable).with_name("lerobot-eval")
    with tempfile.TemporaryDirectory() as out:
        cmd = [str(exe), f"--policy.path={policy}", "--env.type=grasp_cube", *extra, f"--eval.n_episodes={episodes}",
               f"--eval.batch_size={batch}", f"--seed={seed}", f"--output_dir={out}/eval", "--policy.device=cpu"]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "MUJOCO_GL": "egl"})
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            raise SystemExit(f"lerobot-eval failed ({' '.join(cmd)}):\n{proc.stderr[-3000:]}")
        info = json.loads(next(Path(out).rglob("eval_info.json")).read_text())
    agg = info.get("overall") or info["aggregated"]
    return {"pc_success": float(agg["pc_success"]), "avg_sum_reward": float(agg.get("avg_sum_reward", float("nan"))),
            "wall_s": round(wall, 1), "command": " ".join(cmd[1:])}


def main() -> None:
    p = parser(__doc__)
    p.add_argument("--policy", default=str(REPO / "policies" / "grasp_cube_vision"))
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--batch", type=int, default=25)
    p.add_argument("--seeds", type=int, nargs="+", default=[20_000_000])
    p.add_argument("--conditions", nargs="+", default=list(CONDITIONS), choices=list(CONDITIONS))
    args = p.parse_args()
    results = {}
    for name in args.conditions:
        runs = [lerobot_eval(args.policy, CONDITIONS[name], args.episodes, args.batch, s) for s in args.seeds]
        succ = [r["pc_success"] for r in runs]
        results[name] = {"median_pc_success": statistics.median(succ), "worst_pc_success": min(succ),
                         "target_pc_success": TARGETS[name], "pass": min(succ) >= TARGETS[name],
                         "seeds": args.seeds, "runs": runs}
        print(f"{name:24s} success {statistics.median(succ):5.1f}% (worst seed {min(succ):5.1f}%, target "
              f">= {TARGETS[name]:.0f}%)  {'PASS' if min(succ) >= TARGETS[name] else 'FAIL'}  "
              f"[{sum(r['wall_s'] for r in runs):.0f} s]", flush=True)
    write_json(args.json, {"policy": args.policy, "episodes": args.episodes, "results": results})


if __name__ == "__main__":
    main()
