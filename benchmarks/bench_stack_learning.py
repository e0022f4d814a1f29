"""StackBlocks learning benchmark: stack-3 success against wall-clock and env steps, per seed.

Two modes, one JSON (``--json``) and one figure (``--plot``):

* summarise finished runs (what the StackBlocks job of docs/BENCHMARKS.md produced on the GPU machine)::

      python benchmarks/bench_stack_learning.py --from-state OUT/trainer_state_seed1.json \\
          OUT/trainer_state_seed2.json --json docs/results/stack_learning_gpu.json \\
          --plot docs/results/stack_learning_gpu.png

* train here and summarise (small CPU check; the figures are only meaningful on a quiet machine)::

      python benchmarks/bench_stack_learning.py --seeds 1 --max-minutes 5 --json docs/results/stack_learning_2core.json

From each run's history: the deterministic stack-3 evaluation (``eval_success``: held-out level-2
episodes from scratch, taken every ``eval_freq`` iterations once the curriculum reaches level 2),
the training success rate per level, the curriculum level, against training wall-clock and env
steps; and the first time the evaluation reached 50% / 80%.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

from _common import parser, write_json

THRESHOLDS = (0.5, 0.8)


def summarise(history: list[dict], name: str) -> dict:
    curve = [
        {k: h.get(k) for k in ("iteration", "env_steps", "wall_s", "curriculum_level", "eval_success",
                               "success_level0", "success_level1", "success_level2", "bc_loss")}
        for h in history
    ]
    first = {}
    for thr in THRESHOLDS:
        hit = next((h for h in history if h.get("eval_success", -1) >= thr), None)
        first[f"eval_{int(thr * 100)}"] = None if hit is None else {k: hit[k] for k in ("iteration", "env_steps", "wall_s")}
    level_at = {}
    for lv in (1, 2):
        hit = next((h for h in history if h["curriculum_level"] >= lv), None)
        level_at[f"level{lv}"] = None if hit is None else {k: hit[k] for k in ("iteration", "env_steps", "wall_s")}
    evals = [h["eval_success"] for h in history if "eval_success" in h]
    last = history[-1] if history else {}
    return {"run": name, "iterations": last.get("iteration"), "env_steps": last.get("env_steps"),
            "train_wall_s": last.get("wall_s"), "final_level": last.get("curriculum_level"),
            "best_eval_success": max(evals) if evals else None, "last_eval_success": evals[-1] if evals else None,
            "first_reached": first, "curriculum_reached": level_at, "curve": curve}


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for r in rows:
        pts = [c for c in r["curve"] if c["eval_success"] is not None]
        for ax, key, scale in ((axes[0], "wall_s", 1 / 60), (axes[1], "env_steps", 1e-6)):
            line, = ax.plot([c[key] * scale for c in pts], [c["eval_success"] for c in pts], ".-", label=r["run"])
            tr = [c for c in r["curve"] if c["success_level2"] is not None]
            ax.plot([c[key] * scale for c in tr], [c["success_level2"] for c in tr], alpha=0.3, color=line.get_color())
    axes[0].set_xlabel("training wall-clock (min)")
    axes[1].set_xlabel("env steps (millions)")
    axes[0].set_ylabel("stack-3 success (dots: eval, deterministic; faint: training)")
    for ax in axes:
        ax.axhline(0.8, color="grey", ls=":")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=8)
    fig.suptitle("StackBlocks PPO (+ auxiliary BC): three-block stacking success")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main() -> None:
    p = parser(__doc__, plot=True)
    p.add_argument("--from-state", type=Path, nargs="*", default=[], help="trainer_state*.json of finished runs")
    p.add_argument("--seeds", type=int, nargs="*", default=[])
    p.add_argument("--max-minutes", type=float, default=5.0)
    p.add_argument("--config", default="configs/stack_blocks_ppo_cpu.yaml")
    p.add_argument("--out", type=Path, default=Path("outputs/bench_stack_learning"))
    p.add_argument("--eval-freq", type=int, default=10, help="iterations between the in-training stack-3 evaluations")
    p.add_argument("--include", type=Path, nargs="*", default=[],
                   help="summary JSONs written by this script earlier: their runs are kept in the output")
    p.add_argument("extra", nargs="*", help="extra lerobot-grasp-train flags")
    args = p.parse_args()
    if not args.from_state and not args.seeds and not args.include:
        p.error("give --from-state FILE..., --seeds N... or --include JSON...")
    rows = []
    for f in args.include:
        if not f.is_file():
            p.error(f"{f} does not exist")
        rows.extend(json.loads(f.read_text())["runs"])
    for f in args.from_state:
        if not f.is_file():
            p.error(f"{f} does not exist")
        rows.append(summarise(json.loads(f.read_text())["history"], f.stem))
    for seed in args.seeds:
        out = args.out / f"seed{seed}"
        cmd = [sys.executable, "-m", "lerobot_grasp.scripts.train", f"--config_path={args.config}",
               f"--seed={seed}", f"--max_minutes={args.max_minutes}", f"--eval_freq={args.eval_freq}", "--progress_bar=false",
               f"--output_dir={out}", *args.extra]
        subprocess.run(cmd, check=True, env=dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl")))
        state = out / "checkpoints" / "last" / "training_state" / "trainer_state.json"
        rows.append(summarise(json.loads(state.read_text())["history"], f"seed{seed}"))
        write_json(args.json, {"runs": rows})  # keep what is done so far if a later seed is interrupted
    for r in rows:
        print(json.dumps({k: v for k, v in r.items() if k != "curve"}), flush=True)
    write_json(args.json, {"runs": rows})
    if args.plot:
        args.plot.parent.mkdir(parents=True, exist_ok=True)
        plot(rows, args.plot)


if __name__ == "__main__":
    main()
