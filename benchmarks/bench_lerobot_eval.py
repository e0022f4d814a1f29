"""LeRobot 0.7 evaluation throughput: our batched simulator vs LeRobot's per-env path, same run.

    python benchmarks/bench_lerobot_eval.py                          # 50 episodes, batch 50, 3 repeats
    python benchmarks/bench_lerobot_eval.py --episodes 20 --batch 10 --repeats 1 --tag smoke

Each path runs LeRobot's own evaluation loop (``lerobot.scripts.lerobot_eval.eval_policy_all``,
what ``lerobot-eval`` calls) on ``make_env(GraspCubeEnv(...))`` with the scripted expert (a
cheap policy, so the figure is the simulator path's):

* ``batched``: ``--env.vectorization=batched`` (default): LeRobot builds ONE ManipulationVectorEnv
  of ``batch`` envs through our ``vector_env_fns`` (MuJoCo C threads), in this process;
* ``per_env_sync``: ``--env.vectorization=gym``, ``use_async_envs=false``: LeRobot's
  ``LocalVectorEnv`` over ``batch`` gym.make envs stepped one after another;
* ``per_env_async``: ``--env.vectorization=gym``, ``use_async_envs=true`` (lerobot-eval's
  default): one worker process per env.

No videos (``max_episodes_rendered=0``, ``preview_envs=0``), so the figure is stepping. Episodes
end on success or at 125 steps, as in ``lerobot-eval``.  JSON to docs/results/lerobot_eval_<tag>.json.
"""

import json
import os
import platform
import statistics
import time
from pathlib import Path

from _common import parser, write_json

os.environ.setdefault("MUJOCO_GL", "egl")

REPO = Path(__file__).resolve().parents[1]


def run(path: str, episodes: int, batch: int, level: int, seed: int) -> dict:
    import torch
    from lerobot.envs import close_envs, make_env
    from lerobot.policies import make_policy, make_pre_post_processors
    from lerobot.processor import PolicyProcessorPipeline
    from lerobot.scripts.lerobot_eval import eval_policy_all

    import lerobot_grasp.plugin  # noqa: F401
    from lerobot_grasp.envs.configs import GraspCubeEnv
    from lerobot_grasp.policies.grasp_expert.configuration_grasp_expert import GraspExpertConfig

    env_cfg = GraspCubeEnv(
        curriculum_level=level, preview_envs=0, vectorization="batched" if path == "batched" else "gym"
    )
    t0 = time.perf_counter()
    envs = make_env(env_cfg, n_envs=batch, use_async_envs=path == "per_env_async")
    policy_cfg = GraspExpertConfig(device="cpu")
    policy = make_policy(policy_cfg, env_cfg=env_cfg)
    pre, post = make_pre_post_processors(policy_cfg)
    identity = PolicyProcessorPipeline(steps=[])
    t1 = time.perf_counter()
    with torch.no_grad():
        info = eval_policy_all(
            envs=envs, policy=policy, env_preprocessor=identity, env_postprocessor=identity,
            preprocessor=pre, postprocessor=post, n_episodes=episodes, start_seed=seed,
        )
    t2 = time.perf_counter()
    close_envs(envs)
    overall = info["overall"]
    return {
        "path": path, "episodes": overall["n_episodes"], "success": overall["pc_success"],
        "setup_s": t1 - t0, "eval_s": t2 - t1, "episodes_per_s": overall["n_episodes"] / (t2 - t1),
    }


def main() -> None:
    ap = parser(__doc__, json=False, repeats=3)
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--batch", type=int, default=50)
    ap.add_argument("--level", type=int, default=0)
    ap.add_argument("--paths", nargs="+", default=["batched", "per_env_sync", "per_env_async"])
    ap.add_argument("--tag", default="2core")
    args = ap.parse_args()

    rows = []
    for rep in range(args.repeats):
        for path in args.paths:  # interleaved, so a slow minute of a shared machine hits every path
            row = run(path, args.episodes, args.batch, args.level, seed=1000 + rep * args.episodes)
            row["repeat"] = rep
            rows.append(row)
            print(f"{path:14s} rep {rep}: {row['episodes_per_s']:.2f} episodes/s "
                  f"({row['episodes']} episodes in {row['eval_s']:.1f} s, success {row['success']:.0f}%)", flush=True)
    summary = {}
    for path in args.paths:
        rates = [r["episodes_per_s"] for r in rows if r["path"] == path]
        summary[path] = {"median_episodes_per_s": statistics.median(rates), "runs": rates}
    base = summary.get("batched", {}).get("median_episodes_per_s")
    for path in args.paths:
        if base and path != "batched":
            summary[path]["batched_over_this"] = base / summary[path]["median_episodes_per_s"]
    out = {
        "machine": f"{platform.machine()} {os.cpu_count()} CPUs",
        "args": vars(args), "rows": rows, "summary": summary,
    }
    dest = REPO / "docs" / "results" / f"lerobot_eval_{args.tag}.json"
    write_json(dest, out)
    print(json.dumps(summary, indent=1))
    print(f"wrote {dest}")


if __name__ == "__main__":
    main()
