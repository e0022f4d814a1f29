"""Seed sweep: PPO from scratch with the CPU preset on N untuned seeds, judged through lerobot-eval.

    python benchmarks/bench_seed_sweep.py --seeds 100 101 ... 109 [--max-minutes 15] [--json OUT] [--plot OUT]

Per seed: ``lerobot-grasp-train --config_path=configs/grasp_cube_ppo_cpu.yaml --seed=S
--max_minutes=15 --target_success=0.99 --eval_freq=5`` (in-training evaluation: 200 *fresh*
episodes at level 3 each time (the preset's ``eval_episodes``), deterministic, every 5 iterations
once the curriculum is there; evaluation time not counted), then LeRobot's own ``lerobot-eval``
on the checkpoint the run ships (``checkpoints/best``) over 100 *other* held-out episodes at
level 3 (``--seed=1000000``).  A seed passes when that lerobot-eval success is >= 95% within the
training budget.  Training stops at 99% in its own evaluation, not at the first 95%: the best of
many noisy evaluations overstates the policy (first-95% stops shipped 92% policies, and on a
*fixed* evaluation set a 100% read went with 93% on lerobot-eval; docs/BENCHMARKS.md).
"Time to 95%" is read from the run's history: the first in-training evaluation >= 95%.
Resumable: seeds whose result is already in ``--out`` are not rerun.  Reports median and worst
time to the target and success, and a plot of the spread.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

from _common import parser, write_json

EVAL_SEED = 1_000_000


def run_seed(seed: int, args) -> dict:
    out = args.out / f"seed{seed}"
    result_file = out / "sweep_result.json"
    if result_file.exists():
        return json.loads(result_file.read_text())
    if out.exists():  # an interrupted run: start it again from scratch (timings must be clean)
        subprocess.run(["rm", "-rf", str(out)], check=True)
    bin_dir = Path(sys.executable).parent
    cmd = [str(bin_dir / "lerobot-grasp-train"), f"--config_path={args.config}", f"--seed={seed}",
           f"--max_minutes={args.max_minutes}", f"--target_success={args.target}", "--eval_freq=5",
           "--progress_bar=false", f"--output_dir={out}", *args.extra]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    summary = json.loads((out / "train_summary.json").read_text())
    ckpt = out / "checkpoints" / ("best" if (out / "checkpoints" / "best").exists() else "last")
    eval_dir = out / "lerobot_eval"
    subprocess.run([str(bin_dir / "lerobot-eval"), f"--policy.path={ckpt}/pretrained_model", "--env.type=grasp_cube",
                    "--env.curriculum_level=3", f"--eval.n_episodes={args.episodes}", "--eval.batch_size=50",
                    f"--seed={EVAL_SEED}", f"--output_dir={eval_dir}", "--policy.device=cpu"],
                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    info = json.loads((eval_dir / "eval_info.json").read_text())
    overall = info.get("overall", info)
    hist = json.loads((out / "checkpoints" / "last" / "training_state" / "trainer_state.json").read_text())["history"]
    first95 = next((h for h in hist if h.get("eval_success", 0) >= args.pass_threshold), None)
    hit = summary["reached_target_at"]
    row = {"seed": seed, "train_wall_s": summary["train_wall_s"], "process_wall_s": wall,
           "reached_in_training_at_s": first95["wall_s"] if first95 else None,
           "reached_in_training_at_steps": first95["env_steps"] if first95 else None,
           "stop_target_reached_at_s": hit["wall_s"] if hit else None,
           "best_iteration": summary.get("best_iteration"), "best_eval_in_training": summary["best_eval_success"],
           "lerobot_eval_success": overall["pc_success"] / 100.0, "lerobot_eval_episodes": overall["n_episodes"],
           "checkpoint": str(ckpt.resolve())}
    row["passed"] = row["lerobot_eval_success"] >= args.pass_threshold and summary["train_wall_s"] <= args.max_minutes * 60 + 60
    result_file.write_text(json.dumps(row, indent=1))
    return row


def plot(rows: list[dict], path: Path, budget_s: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.6))
    seeds = [str(r["seed"]) for r in rows]
    t = [(r["reached_in_training_at_s"] or r["train_wall_s"]) / 60 for r in rows]
    colours = ["tab:green" if r["reached_in_training_at_s"] else "tab:red" for r in rows]
    a1.bar(seeds, t, color=colours)
    a1.axhline(budget_s / 60, color="k", ls="--", lw=1, label="budget")
    a1.axhline(statistics.median(t), color="tab:blue", ls=":", lw=1.5, label=f"median {statistics.median(t):.1f} min")
    a1.set(xlabel="seed", ylabel="minutes to 95% (in-training eval)", title="time to target, 2 CPU cores")
    a1.legend(fontsize=8)
    s = [100 * r["lerobot_eval_success"] for r in rows]
    a2.bar(seeds, s, color=["tab:green" if r["passed"] else "tab:red" for r in rows])
    a2.axhline(95, color="k", ls="--", lw=1)
    a2.set(xlabel="seed", ylabel="% success (lerobot-eval, 100 ep)", title="shipped checkpoint (best), level 3",
           ylim=(min(s + [90]) - 5, 100))
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    p = parser(__doc__, plot=True)
    p.add_argument("--seeds", type=int, nargs="+", default=list(range(100, 110)))
    p.add_argument("--max-minutes", type=float, default=15.0)
    p.add_argument("--target", type=float, default=0.99, help="in-training evaluation at which training stops")
    p.add_argument("--pass-threshold", type=float, default=0.95, help="lerobot-eval success a seed must reach")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--config", default="configs/grasp_cube_ppo_cpu.yaml")
    p.add_argument("--out", type=Path, default=Path("outputs/bench_seed_sweep"))
    p.add_argument("extra", nargs="*", help="extra lerobot-grasp-train flags")
    args = p.parse_args()
    rows = []
    for seed in args.seeds:
        rows.append(run_seed(seed, args))
        r = rows[-1]
        print(f"seed {seed}: 95% in training at {r['reached_in_training_at_s']} s; lerobot-eval on best "
              f"{100 * r['lerobot_eval_success']:.0f}% -> {'PASS' if r['passed'] else 'FAIL'}", flush=True)
    times = [r["reached_in_training_at_s"] for r in rows if r["reached_in_training_at_s"] is not None]
    succ = [r["lerobot_eval_success"] for r in rows]
    report = {"seeds": args.seeds, "config": args.config, "max_minutes": args.max_minutes,
              "passed": sum(r["passed"] for r in rows), "of": len(rows),
              "median_time_to_target_s": statistics.median(times) if times else None,
              "worst_time_to_target_s": max(times) if len(times) == len(rows) else None,
              "median_lerobot_eval_success": statistics.median(succ), "worst_lerobot_eval_success": min(succ),
              "rows": rows}
    print(json.dumps({k: v for k, v in report.items() if k != "rows"}, indent=1))
    write_json(args.json, report)
    if args.plot:
        plot(rows, args.plot, args.max_minutes * 60)


if __name__ == "__main__":
    main()
