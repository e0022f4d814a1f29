"""Learning benchmark: wall-clock from scratch to >= 95% success at curriculum level 3.

    python benchmarks/bench_learning.py --seeds 1 2 3 --max-minutes 15 [--device cpu] [--json OUT]

Runs ``lerobot-grasp-train --config_path=configs/grasp_cube_ppo.yaml`` per seed with
``--target_success=0.95`` (deterministic evaluation on 100 held-out level-3 episodes every 5
iterations once the curriculum reaches level 3; evaluation time is not counted) and reports,
per seed, the training wall-clock and env steps at which the target was reached (or that it was
not, within the budget), and the median over seeds.
"""

import json
import statistics
import subprocess
import sys
from pathlib import Path

from _common import parser, write_json


def main() -> None:
    p = parser(__doc__)
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    p.add_argument("--max-minutes", type=float, default=15.0)
    p.add_argument("--device", default="cpu")
    p.add_argument("--config", default="configs/grasp_cube_ppo_cpu.yaml")
    p.add_argument("--out", type=Path, default=Path("outputs/bench_learning"))
    p.add_argument("extra", nargs="*", help="extra lerobot-grasp-train flags")
    args = p.parse_args()
    rows = []
    for seed in args.seeds:
        out = args.out / f"seed{seed}"
        cmd = [sys.executable, "-m", "lerobot_grasp.scripts.train", f"--config_path={args.config}",
               f"--seed={seed}", f"--max_minutes={args.max_minutes}", "--target_success=0.95", "--eval_freq=5",
               f"--policy.device={args.device}", "--progress_bar=false", f"--output_dir={out}", *args.extra]
        subprocess.run(cmd, check=True)
        summary = json.loads((out / "train_summary.json").read_text())
        hit = summary["reached_target_at"]
        rows.append({"seed": seed, "reached": hit is not None, "wall_s": hit["wall_s"] if hit else None,
                     "env_steps": hit["env_steps"] if hit else None, "summary": summary})
        print(json.dumps(rows[-1]), flush=True)
    times = [r["wall_s"] for r in rows if r["reached"]]
    result = {"rows": rows, "reached": f"{len(times)}/{len(rows)}",
              "median_wall_s": statistics.median(times) if len(times) == len(rows) else None}
    print(json.dumps({k: v for k, v in result.items() if k != "rows"}))
    write_json(args.json, result)


if __name__ == "__main__":
    main()
