"""Single-env speed of GraspCube-v0 vs gym-hil's PandaPickCube, in one run.

    python benchmarks/bench_single_env.py [--steps 2000] [--repeats 5] [--json OUT]

Measures env steps/s and simulated seconds per wall second (steps/s x control period) for
state-only observations and with both cameras at 128x128, with random actions and resets on
episode end.  Ours runs curriculum level 0 (one cube on the table, like gym-hil's task; the five
level-3 distractors are parked) and, state-only, level 3 (five distractors on the table).  gym-hil pins mujoco < 3.9, so it runs in its own venv
(benchmarks/peers/setup_gym_hil.sh creates it; this script calls it when missing) as a
subprocess of this same run.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
from _common import cpu_model, parser, write_json  # noqa: E402

import lerobot_grasp  # noqa: E402,F401  (gym ids)

HERE = Path(__file__).resolve().parent
PEER_PY = HERE / "peers" / ".venv-gym-hil" / "bin" / "python"


def bench_ours(mode: str, steps: int, repeats: int, level: int = 0) -> dict:
    obs_type = "state" if mode == "state" else "pixels_state"
    env = gym.make("lerobot_grasp/GraspCube-v0", obs_type=obs_type, image_size=(128, 128), curriculum_level=level)
    control_dt = 1.0 / env.unwrapped.metadata["render_fps"]
    rng = np.random.default_rng(0)
    runs = []
    env.reset(seed=0)
    for r in range(repeats):
        actions = rng.uniform(-1, 1, size=(steps, 8))
        t0 = time.perf_counter()
        for a in actions:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        runs.append(steps / (time.perf_counter() - t0))
    env.close()
    med = statistics.median(runs)
    return {"env": "lerobot_grasp/GraspCube-v0", "mode": mode, "curriculum_level": level, "control_dt": control_dt,
            "steps_per_s_median": med, "sim_s_per_wall_s_median": med * control_dt, "all_runs": runs}


def bench_peer(mode: str, steps: int, repeats: int) -> dict | None:
    if not PEER_PY.exists():
        subprocess.run(["bash", str(HERE / "peers" / "setup_gym_hil.sh")], check=True)
    out = Path(f"/tmp/gym_hil_{mode}.json")
    subprocess.run(
        [str(PEER_PY), str(HERE / "peers" / "gym_hil_speed.py"), "--mode", mode, "--steps", str(steps),
         "--repeats", str(repeats), "--json", str(out)],
        check=True, env=dict(os.environ, MUJOCO_GL="egl"), capture_output=True,
    )
    return json.loads(out.read_text())


def main() -> None:
    p = parser(__doc__, repeats=5)
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--pixel-steps", type=int, default=300)
    p.add_argument("--peer-pixel-steps", type=int, default=40)
    args = p.parse_args()
    results = {"machine": f"{os.uname().nodename} ({os.cpu_count()} cpus, {cpu_model()})"}
    results["ours_state"] = bench_ours("state", args.steps, args.repeats)
    results["peer_state"] = bench_peer("state", args.steps, args.repeats)
    results["ours_state_level3"] = bench_ours("state", args.steps, args.repeats, level=3)
    results["ours_pixels"] = bench_ours("pixels", args.pixel_steps, 3)
    results["peer_pixels"] = bench_peer("pixels", args.peer_pixel_steps, 3)
    for mode in ("state", "pixels"):
        ours, peer = results[f"ours_{mode}"], results[f"peer_{mode}"]
        results[f"ratio_{mode}"] = ours["sim_s_per_wall_s_median"] / peer["sim_s_per_wall_s_median"]
    print("| mode | ours steps/s | ours sim s / wall s | gym-hil steps/s | gym-hil sim s / wall s | ratio (sim s/wall s) |")
    print("|---|---|---|---|---|---|")
    for mode in ("state", "pixels"):
        o, g = results[f"ours_{mode}"], results[f"peer_{mode}"]
        print(f"| {mode} | {o['steps_per_s_median']:.0f} | {o['sim_s_per_wall_s_median']:.1f} | "
              f"{g['steps_per_s_median']:.1f} | {g['sim_s_per_wall_s_median']:.2f} | {results[f'ratio_{mode}']:.1f}x |")
    l3 = results["ours_state_level3"]
    print(f"| state, level 3 (5 distractors on the table) | {l3['steps_per_s_median']:.0f} | "
          f"{l3['sim_s_per_wall_s_median']:.1f} | | | {l3['sim_s_per_wall_s_median'] / results['peer_state']['sim_s_per_wall_s_median']:.1f}x |")
    write_json(args.json, results)


if __name__ == "__main__":
    main()
