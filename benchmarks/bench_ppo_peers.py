"""Our PPO against rsl_rl's (``rsl-rl-lib``) on the same batched env, config and budget.

    python benchmarks/bench_ppo_peers.py --seeds 1 2 3 --device cuda --config configs/grasp_cube_ppo.yaml \
        --max-minutes 6 --json docs/results/ppo_vs_rsl_rl.json

Per seed, runs ``lerobot-grasp-train`` and ``benchmarks/peers/rsl_rl_grasp.py`` (alternating, in
the same job, so both see the same machine) to >= 95% deterministic success on 100 held-out
level-3 episodes, and reports the time-to-target of each, the ratio ours/rsl_rl (median over
seeds; a run that misses the target within the budget counts as the budget), env steps, and the
median seconds per PPO update (update throughput: samples per second through the update).
"""

import json
import statistics
import subprocess
import sys
from pathlib import Path

from _common import parser, write_json

HERE = Path(__file__).resolve().parent


def run(cmd: list[str], summary: Path) -> dict:
    subprocess.run(cmd, check=True)
    return json.loads(summary.read_text())


def main() -> None:
    p = parser(__doc__)
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    p.add_argument("--max-minutes", type=float, default=15.0)
    p.add_argument("--device", default="cpu")
    p.add_argument("--config", default="configs/grasp_cube_ppo_cpu.yaml")
    p.add_argument("--out", type=Path, default=Path("outputs/bench_ppo_peers"))
    p.add_argument("--only", choices=["ours", "rsl_rl"], default=None)
    args = p.parse_args()
    rows = []
    for seed in args.seeds:
        row = {"seed": seed}
        if args.only != "rsl_rl":
            out = args.out / f"ours_seed{seed}"
            row["ours"] = run([sys.executable, "-m", "lerobot_grasp.scripts.train", f"--config_path={args.config}",
                               f"--seed={seed}", f"--max_minutes={args.max_minutes}", "--target_success=0.95",
                               "--eval_freq=5", f"--policy.device={args.device}", "--progress_bar=false",
                               f"--output_dir={out}"], out / "train_summary.json")
        if args.only != "ours":
            out = args.out / f"rsl_rl_seed{seed}"
            s = run([sys.executable, str(HERE / "peers" / "rsl_rl_grasp.py"), f"--config_path={args.config}",
                     f"--seed={seed}", f"--max_minutes={args.max_minutes}", f"--device={args.device}",
                     f"--output_dir={out}"], out / "train_summary.json")
            s.pop("history", None)
            row["rsl_rl"] = s
        rows.append(row)
        print(json.dumps(row), flush=True)

    budget = args.max_minutes * 60

    def t(s: dict) -> float:
        return s["reached_target_at"]["wall_s"] if s["reached_target_at"] else budget

    result = {"config": args.config, "device": args.device, "budget_s": budget, "rows": rows}
    for name in ("ours", "rsl_rl"):
        runs = [r[name] for r in rows if name in r]
        if runs:
            result[name] = {"reached": f"{sum(bool(s['reached_target_at']) for s in runs)}/{len(runs)}",
                            "median_time_to_95_s": statistics.median(t(s) for s in runs),
                            "median_update_s": statistics.median(s["median_update_s"] for s in runs)}
    if "ours" in result and "rsl_rl" in result:
        result["ratio_time_to_95_ours_over_rsl_rl"] = (result["ours"]["median_time_to_95_s"]
                                                       / result["rsl_rl"]["median_time_to_95_s"])
        result["ratio_update_s_ours_over_rsl_rl"] = (result["ours"]["median_update_s"]
                                                     / result["rsl_rl"]["median_update_s"])
    print(json.dumps({k: v for k, v in result.items() if k != "rows"}, indent=1))
    write_json(args.json, result)


if __name__ == "__main__":
    main()
