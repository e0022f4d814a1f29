#!/usr/bin/env python
"""Speed benchmark of gym-hil's PandaPickCube base env (peer comparison).

Run inside benchmarks/peers/.venv-gym-hil (see setup_gym_hil.sh), e.g.

    MUJOCO_GL=egl benchmarks/peers/.venv-gym-hil/bin/python \
        benchmarks/peers/gym_hil_speed.py --mode state --steps 2000 --repeats 5

Env: ``gym_hil/PandaPickCubeBase-v0`` -> ``gym_hil.envs:PandaPickCubeGymEnv``
(no keyboard/gamepad/viewer/EE-action wrappers; gym.make only adds TimeLimit(100)).
Modes:
  state  : image_obs=False, obs = {agent_pos (18,), environment_state (3,)}
  pixels : image_obs=True, obs adds pixels/front + pixels/wrist, each rendered at
           HxW (default 128x128) every step via the env's own mujoco.Renderer.
Note: the base env always constructs a mujoco.Renderer in __init__ (even in state
mode), so a GL backend (MUJOCO_GL=egl/osmesa) is needed in both modes.

control_dt is taken from the env itself: physics timestep (model.opt.timestep)
times the number of mj_step calls per env.step (env._n_substeps).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from importlib.metadata import version

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import gym_hil  # noqa: E402,F401  (registers the env ids)
from gym_hil import GymRenderingSpec  # noqa: E402

ENV_ID = "gym_hil/PandaPickCubeBase-v0"


def make_env(mode: str, size: int, seed: int) -> gym.Env:
    kwargs = dict(seed=seed, image_obs=(mode == "pixels"))
    if mode == "pixels":
        kwargs["render_spec"] = GymRenderingSpec(height=size, width=size)
    return gym.make(ENV_ID, disable_env_checker=True, **kwargs)


def run_once(env: gym.Env, steps: int, warmup: int, rng: np.random.Generator,
             action_scale: float) -> dict:
    low, high = env.action_space.low, env.action_space.high
    scale = np.ones_like(low)
    scale[:3] = action_scale  # only the xyz mocap deltas are scaled

    def sample():
        return (rng.uniform(low, high) * scale).astype(np.float32)

    env.reset()
    for _ in range(warmup):
        _, _, term, trunc, _ = env.step(sample())
        if term or trunc:
            env.reset()
    env.reset()
    resets = 0
    actions = [sample() for _ in range(steps)]  # pre-sample: time env only
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
            resets += 1
    wall = time.perf_counter() - t0
    return {"wall_s": wall, "steps": steps, "resets": resets, "steps_per_s": steps / wall}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--warmup", type=int, default=200)
    p.add_argument("--mode", choices=["state", "pixels"], default="state")
    p.add_argument("--size", type=int, default=128, help="camera H=W in pixels mode")
    p.add_argument("--action-scale", type=float, default=1.0,
                   help="scale on xyz action dims (base env: raw metres of mocap delta per step; "
                        "gym-hil's EEActionWrapper uses 0.025)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", dest="json_out", default=None)
    args = p.parse_args(argv)

    env = make_env(args.mode, args.size, args.seed)
    base = env.unwrapped
    physics_dt = float(base.model.opt.timestep)
    n_substeps = int(base._n_substeps)
    control_dt = physics_dt * n_substeps
    nominal = float(base.control_dt)
    if abs(control_dt - nominal) > 1e-9:
        print(f"warning: effective control_dt {control_dt} != nominal {nominal}", file=sys.stderr)

    if args.mode == "pixels":
        obs, _ = env.reset(seed=args.seed)
        shapes = {k: v.shape for k, v in obs["pixels"].items()}
        assert all(s == (args.size, args.size, 3) for s in shapes.values()), shapes

    rng = np.random.default_rng(args.seed)
    runs = []
    for r in range(args.repeats):
        res = run_once(env, args.steps, args.warmup if r == 0 else 0, rng, args.action_scale)
        res["sim_s_per_wall_s"] = res["steps_per_s"] * control_dt
        runs.append(res)
        print(f"[{args.mode}] run {r}: {res['steps_per_s']:.1f} steps/s, "
              f"{res['sim_s_per_wall_s']:.2f} sim-s/wall-s, resets={res['resets']}", flush=True)
    env.close()

    out = {
        "env_id": ENV_ID,
        "mode": args.mode,
        "image_size": args.size if args.mode == "pixels" else None,
        "cameras": ["front", "handcam_rgb"] if args.mode == "pixels" else [],
        "control_dt": control_dt,
        "physics_dt": physics_dt,
        "n_substeps": n_substeps,
        "action_scale_xyz": args.action_scale,
        "steps": args.steps,
        "repeats": args.repeats,
        "steps_per_s_median": statistics.median(r["steps_per_s"] for r in runs),
        "sim_s_per_wall_s_median": statistics.median(r["sim_s_per_wall_s"] for r in runs),
        "all_runs": runs,
        "mujoco_version": mujoco.__version__,
        "gym_hil_version": version("gym-hil"),
        "mujoco_gl": os.environ.get("MUJOCO_GL"),
        "python": sys.version.split()[0],
    }
    print(json.dumps({k: out[k] for k in ("env_id", "mode", "control_dt", "steps_per_s_median",
                                          "sim_s_per_wall_s_median")}))
    if args.json_out:
        os.makedirs(os.path.dirname(os.path.abspath(args.json_out)), exist_ok=True)
        with open(args.json_out, "w") as f:
            json.dump(out, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
