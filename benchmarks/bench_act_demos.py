"""ACT success against the number of expert demonstrations (GPU-sized; offline, repo + venv only).

    python benchmarks/bench_act_demos.py --demos 10 25 50 100 --steps 30000 --device cuda      # the figure
    python benchmarks/bench_act_demos.py --demos 2 4 --steps 2 --eval-episodes 2 --tiny --tag smoke  # a check
    python benchmarks/bench_act_demos.py --obs state --device cpu --steps 4000 --lr 1e-4 --dim-model 256 --tag state_2core
                                          # state-only ACT (no camera backbone): what a few CPU cores can train

1. records ``max(--demos)`` scripted-expert episodes with both cameras (lerobot-grasp-record, the
   env options of configs/act_grasp_cube.yaml; reused when already there);
2. for each N trains LeRobot's ACT with ``lerobot-train --config_path=configs/act_grasp_cube.yaml``
   on the first N episodes (``--dataset.episodes``), no env eval during training;
3. evaluates the last checkpoint with ``lerobot-eval`` on ``--eval-episodes`` held-out episodes in
   grasp_cube (same level and cameras).

Writes docs/results/act_demos_<tag>.json (+ .png): success rate (Wilson 95% interval) per N.
"""

import json
import math
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from _common import parser, write_json

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
ENV_COMMON = ["--env.type=grasp_cube", "--env.image_size=96", "--env.curriculum_level=1", "--env.action_mode=joint_pos"]
TINY = ["--policy.dim_model=32", "--policy.dim_feedforward=64", "--policy.n_heads=2", "--policy.n_encoder_layers=1",
        "--policy.chunk_size=10", "--policy.n_action_steps=10"]


def wilson(k: int, n: int, z: float = 1.96) -> list[float]:
    if n == 0:
        return [float("nan"), float("nan")]
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return [max(0.0, c - h), min(1.0, c + h)]


def run(cmd: list[str], log: Path) -> None:
    t = time.perf_counter()
    with open(log, "w") as f:
        proc = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, cwd=REPO,
                              env=dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl")))
    if proc.returncode != 0:
        raise SystemExit(f"command failed ({log}):\n  {' '.join(cmd)}\n" + log.read_text()[-3000:])
    print(f"  done in {time.perf_counter() - t:.0f} s ({log.name})")


def main() -> None:
    p = parser(__doc__, json=False)
    p.add_argument("--demos", type=int, nargs="+", default=[10, 25, 50, 100])
    p.add_argument("--steps", type=int, default=30000)
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--eval-episodes", type=int, default=50)
    p.add_argument("--device", default="cuda")
    p.add_argument("--workdir", type=Path, default=REPO / "outputs" / "bench_act_demos")
    p.add_argument("--tiny", action="store_true", help="a tiny ACT (for checking the script on a CPU)")
    p.add_argument("--tag", default="gpu")
    p.add_argument("--obs", choices=["pixels", "state"], default="pixels",
                   help="pixels: front+wrist cameras and robot state (the config's setting); state: robot state and "
                        "the cube's pose (observation.environment_state), no camera backbone")
    p.add_argument("--lr", type=float, default=None, help="ACT learning rate (the config's, 1e-5, when not given)")
    p.add_argument("--dim-model", type=int, default=None, help="ACT transformer width (the config's, 512, when not given)")
    p.add_argument("--merge", action="store_true",
                   help="keep the rows of an existing act_demos_<tag>.json for the N not run now (same settings only)")
    args = p.parse_args()
    obs_arg = f"--env.obs_type={'pixels_state' if args.obs == 'pixels' else 'state'}"
    env_args = [*ENV_COMMON, obs_arg]
    act_args = ([f"--policy.optimizer_lr={args.lr}", f"--policy.optimizer_lr_backbone={args.lr}"] if args.lr else []) + \
        ([f"--policy.dim_model={args.dim_model}"] if args.dim_model else [])
    work = args.workdir / args.obs
    work.mkdir(parents=True, exist_ok=True)
    demos_root = work / "demos"
    n_max = max(args.demos)
    have = json.loads((demos_root / "meta" / "info.json").read_text())["total_episodes"] if demos_root.exists() else 0
    if have < n_max:
        print(f"recording {n_max} expert demonstrations (have {have})")
        run([str(BIN / "lerobot-grasp-record"), "--policy.type=grasp_expert", *env_args, f"--num_episodes={n_max}",
             "--num_envs=25", "--dataset.repo_id=bench/act_demos", f"--dataset.root={demos_root}", "--seed=0",
             "--progress_bar=false", f"--resume={'true' if have else 'false'}"], work / "record.log")
    rows = []
    for n in sorted(args.demos):
        out = work / f"act_{n}"
        print(f"ACT on {n} demonstrations, {args.steps} steps")
        if not (out / "checkpoints" / "last").exists():
            run([str(BIN / "lerobot-train"), "--config_path=configs/act_grasp_cube.yaml", "--dataset.repo_id=bench/act_demos",
                 f"--dataset.root={demos_root}", f"--dataset.episodes=[{','.join(map(str, range(n)))}]",
                 f"--steps={args.steps}", f"--batch_size={args.batch_size}", "--env_eval_freq=0",
                 f"--save_freq={args.steps}", f"--policy.device={args.device}", f"--output_dir={out}",
                 "--num_workers=4" if not args.tiny else "--num_workers=0", obs_arg,
                 *act_args, *(TINY if args.tiny else [])],
                work / f"train_{n}.log")
        ev = work / f"eval_{n}"
        bs = min(args.eval_episodes, 25)
        run([str(BIN / "lerobot-eval"), f"--policy.path={out / 'checkpoints' / 'last' / 'pretrained_model'}", *env_args,
             f"--eval.n_episodes={args.eval_episodes}", f"--eval.batch_size={bs}", "--eval.use_async_envs=false",
             f"--policy.device={args.device}", "--env.render_height=96", "--env.render_width=128", "--seed=100000",
             f"--output_dir={ev}"], work / f"eval_{n}.log")
        overall = json.loads((ev / "eval_info.json").read_text())["overall"]
        k = round(overall["pc_success"] / 100 * overall["n_episodes"])
        rows.append({"demos": n, "success_rate": k / overall["n_episodes"], "ci95": wilson(k, overall["n_episodes"]),
                     "eval_episodes": overall["n_episodes"], "avg_sum_reward": overall["avg_sum_reward"]})
        print(f"  {n} demos: success {100 * rows[-1]['success_rate']:.0f}%")
    inputs = "96x96 front+wrist cameras + robot state" if args.obs == "pixels" else "robot state + cube pose, no cameras"
    result = {"benchmark": f"ACT success vs number of expert demonstrations (grasp_cube level 1, {inputs})",
              "obs": args.obs, "steps": args.steps, "batch_size": args.batch_size, "device": args.device, "tiny": args.tiny,
              "lr": args.lr or 1e-5, "dim_model": args.dim_model or 512,
              "config": "configs/act_grasp_cube.yaml", "results": rows}
    dest = REPO / "docs" / "results" / f"act_demos_{args.tag}.json"
    if args.merge and dest.exists():
        old = json.loads(dest.read_text())
        settings = ("obs", "steps", "batch_size", "device", "tiny", "lr", "dim_model")
        differ = [k for k in settings if old.get(k) != result[k]]
        if differ:
            raise SystemExit(f"--merge: {dest} was made with other settings ({', '.join(differ)}); use another --tag")
        ran = {r["demos"] for r in rows}
        result["results"] = sorted([r for r in old["results"] if r["demos"] not in ran] + rows, key=lambda r: r["demos"])
        rows = result["results"]
    write_json(dest, result)
    _plot(rows, dest.with_suffix(".png"), result["benchmark"])
    print(f"wrote {dest}")


def _plot(rows, path, title) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = [r["demos"] for r in rows]
    y = [r["success_rate"] for r in rows]
    lo = [max(0.0, r["success_rate"] - r["ci95"][0]) for r in rows]
    hi = [max(0.0, r["ci95"][1] - r["success_rate"]) for r in rows]
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.errorbar(x, y, yerr=[lo, hi], marker="o", capsize=3)
    ax.set_xscale("log")
    ax.set_xticks(x, [str(v) for v in x])
    ax.minorticks_off()
    ax.set_xlabel("expert demonstrations")
    ax.set_ylabel("success rate (95% CI)")
    ax.set_ylim(0, 1.05)
    ax.set_title(textwrap.fill(title, 60), fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    main()
