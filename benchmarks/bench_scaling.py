"""Distributed PPO scaling: ``torchrun --nproc_per_node=K lerobot-grasp-train`` for several K.

    python benchmarks/bench_scaling.py --ks 1 2 4 --config configs/grasp_cube_ppo.yaml \
        --iterations 30 --device cuda --backend gloo --json docs/results/scaling.json

Weak scaling: every rank steps its own ``num_envs`` batch (the config's), so K ranks collect K
times the samples per iteration.  Per K it reports total env steps/s over the whole run
(rollouts + updates), median rollout and update seconds per iteration, and the scaling
efficiency ``sps(K) / (K * sps(1))``.  On one host the ranks split its cores (each rank's
physics thread pool gets cores/K), so with the physics CPU-bound the ideal is flat total
throughput, and the figure shows the cost of the extra processes and all-reduces; with K hosts
(or K GPUs and enough cores) it is the usual efficiency.  Every run also checks that the ranks'
parameters are identical after every update (the trainer raises otherwise).
"""

import json
import subprocess
import sys
from pathlib import Path

from _common import parser, write_json


def main() -> None:
    p = parser(__doc__)
    p.add_argument("--ks", type=int, nargs="+", default=[1, 2, 4])
    p.add_argument("--config", default="configs/grasp_cube_ppo.yaml")
    p.add_argument("--iterations", type=int, default=30)
    p.add_argument("--device", default="cpu")
    p.add_argument("--backend", default=None, help="nccl | gloo (default: the trainer's)")
    p.add_argument("--out", type=Path, default=Path("outputs/bench_scaling"))
    p.add_argument("extra", nargs="*", help="extra lerobot-grasp-train flags")
    args = p.parse_args()
    rows = []
    for k in args.ks:
        out = args.out / f"k{k}"
        cmd = [sys.executable, "-m", "torch.distributed.run", f"--nproc_per_node={k}", "--master_port=29533",
               "-m", "lerobot_grasp.scripts.train", f"--config_path={args.config}",
               f"--max_iterations={args.iterations}", f"--save_freq={args.iterations}", "--eval_freq=0",
               f"--policy.device={args.device}", "--progress_bar=false", f"--output_dir={out}", *args.extra]
        if args.backend:
            cmd.append(f"--dist_backend={args.backend}")
        if k == 1:  # no torchrun for one rank: the plain trainer
            cmd = [sys.executable, *cmd[cmd.index("-m", 3):]]
        subprocess.run(cmd, check=True)
        s = json.loads((out / "train_summary.json").read_text())
        rows.append({"k": k, "env_steps": s["env_steps"], "train_wall_s": s["train_wall_s"],
                     "env_steps_per_s": s["env_steps"] / s["train_wall_s"],
                     "median_rollout_s": s["median_rollout_s"], "median_update_s": s["median_update_s"],
                     "final_curriculum_level": s["final_curriculum_level"]})
        print(json.dumps(rows[-1]), flush=True)
    base = next((r for r in rows if r["k"] == 1), None)
    for r in rows:
        r["efficiency"] = r["env_steps_per_s"] / (r["k"] * base["env_steps_per_s"]) if base else None
    result = {"config": args.config, "device": args.device, "backend": args.backend, "iterations": args.iterations,
              "rows": rows}
    print(json.dumps(result, indent=1))
    write_json(args.json, result)


if __name__ == "__main__":
    main()
