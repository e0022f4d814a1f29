"""Batched GraspCube throughput against raw MuJoCo and gymnasium's vector envs, in one run.

    python benchmarks/bench_batched.py [--num-envs 1 64 512 2048 4096] [--level 3] [--json OUT]

For each N: env steps/s and physics steps/s of our VectorEnv (random actions, SAME_STEP
autoreset), memory per env, and in the same process

* raw ``mujoco.rollout`` of the same model with the same ``frame_skip`` and thread count,
  from the same initial states (the physics limit; ratio target >= 0.85 at N >= 512);
* gymnasium ``SyncVectorEnv`` / ``AsyncVectorEnv`` over the single env (ratio target >= 10x),
  at the env counts where they are practical (``--sync-max``, ``--async-envs``).

At level 3 every env has the five distractors on the table, so one MjModel describes every env
exactly and ``rollout`` simulates the identical scene.  At other levels the parked distractors
(no collisions, gravity-compensated) are written into the rollout model the same way.
"""

from __future__ import annotations

import gc
import os
import resource
import statistics
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from _common import cpu_model, parser, write_json  # noqa: E402
from mujoco import rollout  # noqa: E402

from lerobot_grasp.envs.engine import default_num_threads  # noqa: E402
from lerobot_grasp.envs.tasks.grasp_cube import GraspCubeConfig, GraspCubeTask  # noqa: E402
from lerobot_grasp.envs.vector_env import ManipulationVectorEnv  # noqa: E402

TARGET_PHYSICS_STEPS = 400_000  # per timed repeat


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def timed(fn, steps: int, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(steps)
        out.append(time.perf_counter() - t0)
    return out


def bench_ours(n: int, level: int, repeats: int, threads: int) -> tuple[dict, ManipulationVectorEnv]:
    before = rss_mb()
    env = ManipulationVectorEnv(GraspCubeTask, GraspCubeConfig(curriculum_level=level), num_envs=n, num_threads=threads)
    env.reset(seed=0)
    mem = (rss_mb() - before) / n
    rng = np.random.default_rng(0)
    pool = rng.uniform(-1, 1, size=(8, n, env.action_dim))
    steps = max(3, TARGET_PHYSICS_STEPS // (n * env.frame_skip))

    def run(k):
        for i in range(k):
            env.step(pool[i % 8])

    run(2)
    times = timed(run, steps, repeats)
    sps = [steps * n / t for t in times]
    return {"env_steps_per_s": statistics.median(sps), "physics_steps_per_s": statistics.median(sps) * env.frame_skip,
            "runs_env_steps_per_s": sps, "mem_mb_per_env": mem, "steps": steps}, env


def bench_rollout(env: ManipulationVectorEnv, repeats: int, threads: int) -> dict:
    n, fs = env.num_envs, env.frame_skip
    model = env.sim.get_model(0)  # the exact per-env model of env 0 (same for every env at one level)
    nstate = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    data = mujoco.MjData(model)
    init = np.empty((n, nstate))
    for i in range(n):
        data.qpos[:] = env.sim.qpos[i]
        data.qvel[:] = env.sim.qvel[i]
        mujoco.mj_getState(model, data, init[i], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    ctrl = np.repeat(env.sim.ctrl[:, None, :], fs, axis=1).copy()
    datas = [mujoco.MjData(model) for _ in range(threads)]
    steps = max(3, TARGET_PHYSICS_STEPS // (n * fs))
    state_out = np.empty((n, fs, nstate))
    sens_out = np.empty((n, fs, model.nsensordata))
    with rollout.Rollout(nthread=threads if threads > 1 else 0) as r:
        def run(k):
            for _ in range(k):
                r.rollout(model, datas if threads > 1 else datas[0], init, ctrl, state=state_out, sensordata=sens_out)

        run(1)
        times = timed(run, steps, repeats)
    sps = [steps * n * fs / t for t in times]
    return {"physics_steps_per_s": statistics.median(sps), "runs": sps}


def bench_gym_vector(kind: str, n: int, level: int, repeats: int) -> dict:
    env = gym.make_vec(
        "lerobot_grasp/GraspCube-v0", num_envs=n, vectorization_mode="async" if kind == "async" else "sync",
        vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}, curriculum_level=level,
    )
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    pool = rng.uniform(-1, 1, size=(8, n, 8)).astype(np.float32)
    steps = max(3, min(400, TARGET_PHYSICS_STEPS // (n * 8 * 4)))

    def run(k):
        for i in range(k):
            env.step(pool[i % 8])

    run(2)
    times = timed(run, steps, repeats)
    env.close()
    sps = [steps * n / t for t in times]
    return {"env_steps_per_s": statistics.median(sps), "runs": sps}


def main() -> None:
    p = parser(__doc__, repeats=3)
    p.add_argument("--num-envs", type=int, nargs="+", default=[1, 64, 512, 2048, 4096])
    p.add_argument("--level", type=int, default=3)
    p.add_argument("--threads", type=int, default=None, help="default: all usable cores")
    p.add_argument("--sync-max", type=int, default=512, help="largest N for SyncVectorEnv")
    p.add_argument("--async-envs", type=int, nargs="*", default=None, help="N for AsyncVectorEnv (default: cores)")
    args = p.parse_args()
    cores = default_num_threads(1 << 20)
    async_envs = args.async_envs if args.async_envs is not None else [cores]
    results = {
        "machine": f"{os.uname().nodename}: {cores} usable cores, {cpu_model()}",
        "mujoco": mujoco.__version__, "level": args.level, "rows": [],
    }
    print(f"# {results['machine']}, mujoco {mujoco.__version__}, curriculum level {args.level}")
    print("| N | env steps/s | physics steps/s | MB/env | raw rollout physics steps/s | ours / rollout | "
          "Sync env steps/s | ours / Sync | Async env steps/s | ours / Async |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for n in args.num_envs:
        threads = args.threads or default_num_threads(n)
        ours, env = bench_ours(n, args.level, args.repeats, threads)
        raw = bench_rollout(env, args.repeats, threads)
        env.close()
        del env
        gc.collect()
        row = {"num_envs": n, "threads": threads, "ours": ours, "rollout": raw,
               "ratio_rollout": ours["physics_steps_per_s"] / raw["physics_steps_per_s"]}
        if n <= args.sync_max:
            row["sync"] = bench_gym_vector("sync", n, args.level, args.repeats)
            row["ratio_sync"] = ours["env_steps_per_s"] / row["sync"]["env_steps_per_s"]
        if n in async_envs:
            row["async"] = bench_gym_vector("async", n, args.level, args.repeats)
            row["ratio_async"] = ours["env_steps_per_s"] / row["async"]["env_steps_per_s"]
        results["rows"].append(row)
        f = lambda k, sub="env_steps_per_s": f"{row[k][sub]:.0f}" if k in row else "-"  # noqa: E731
        r = lambda k: f"{row[k]:.2f}x" if k in row else "-"  # noqa: E731
        print(f"| {n} | {ours['env_steps_per_s']:.0f} | {ours['physics_steps_per_s']:.0f} | {ours['mem_mb_per_env']:.2f} | "
              f"{raw['physics_steps_per_s']:.0f} | {row['ratio_rollout']:.2f} | {f('sync')} | {r('ratio_sync')} | "
              f"{f('async')} | {r('ratio_async')} |", flush=True)
    results["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    write_json(args.json, results)


if __name__ == "__main__":
    main()
