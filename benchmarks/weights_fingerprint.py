"""Fingerprint of two seeded short training runs: the weights a refactor must leave bit-identical.

    python benchmarks/weights_fingerprint.py [--out outputs/fingerprint] [--json FILE]

Runs ``lerobot-grasp-train`` twice on this checkout, seed 5, CPU:
GraspCube (``configs/grasp_cube_ppo_cpu.yaml``, 64 envs, 6 iterations at curriculum level 3 with
evaluations every 3) and StackBlocks (``configs/stack_blocks_ppo_cpu.yaml``, 32 envs, 4 iterations
at level 2: the expert-BC term and evaluations every 2).  Prints, per run, the SHA-256 of
``checkpoints/last/pretrained_model/model.safetensors`` and the per-iteration (level, mean return,
evaluation) history.  Two checkouts agree when both lines match; run both on the same machine
(MuJoCo and torch on other CPUs may round differently).  About a minute on 2 cores.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import sys
from pathlib import Path

from _common import parser, write_json

ROOT = Path(__file__).resolve().parents[1]
RUNS = {
    "grasp_cube": ["--config_path=configs/grasp_cube_ppo_cpu.yaml", "--num_envs=64", "--max_iterations=6",
                   "--eval_freq=3", "--eval_episodes=16", "--save_freq=3", "--target_success=1.0",
                   "--curriculum.start_level=3"],
    "stack_blocks": ["--config_path=configs/stack_blocks_ppo_cpu.yaml", "--num_envs=32", "--max_iterations=4",
                     "--eval_freq=2", "--eval_episodes=8", "--save_freq=2", "--curriculum.start_level=2"],
}


def fingerprint(name: str, args: list[str], out: Path) -> dict:
    run_dir = out / name
    if run_dir.exists():
        shutil.rmtree(run_dir)
    cmd = [sys.executable, "-m", "lerobot_grasp.scripts.train", *args, "--seed=5", "--progress_bar=false",
           f"--output_dir={run_dir}"]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{name}: training failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    last = run_dir / "checkpoints" / "last"
    sha = hashlib.sha256((last / "pretrained_model" / "model.safetensors").read_bytes()).hexdigest()
    history = json.loads((last / "training_state" / "trainer_state.json").read_text())["history"]
    rows = [(h["iteration"], h["curriculum_level"], round(h["mean_return"], 4) if h["mean_return"] == h["mean_return"]
             else None, h.get("eval_success")) for h in history]
    return {"sha256": sha, "history": rows}


def main() -> None:
    p = parser(__doc__)
    p.add_argument("--out", type=Path, default=ROOT / "outputs" / "fingerprint")
    args = p.parse_args()
    results = {}
    for name, run_args in RUNS.items():
        results[name] = fingerprint(name, run_args, args.out)
        print(f"{name}: {results[name]['sha256'][:16]}  {results[name]['history']}", flush=True)
    if args.json:
        write_json(args.json, results)


if __name__ == "__main__":
    main()
