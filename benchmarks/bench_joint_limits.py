"""Joint speed, acceleration and jerk of the simulated Panda against its published limits.

    python benchmarks/bench_joint_limits.py [--envs 64] [--steps 120] [--json OUT]
    python benchmarks/bench_joint_limits.py --substep-profile joint_pos

For every action mode and four action sequences (uniform random, full-scale random sign "bang",
full-scale square waves of 2 and 6 control steps), ``--envs`` envs at curriculum level 3 run one
episode; the arm's joint velocities are sampled at every physics step (substeps stepped one at a
time, bit-identical to the env's own stepping) with all contacts on, and again with the robot's
contacts off (free motion).  Acceleration and jerk are finite differences over the physics step.
Prints the peak of each as a multiple of the Franka limits (velocity 2.175 / 2.61 rad/s,
acceleration 15 / 7.5 / 10 / 12.5 / 15 / 20 / 20 rad/s^2, jerk 7500 ... 10000 rad/s^3).
"""

from __future__ import annotations


import gymnasium as gym
import mujoco
import numpy as np
from _common import parser, write_json

import lerobot_grasp.plugin  # noqa: F401
from lerobot_grasp.envs.robot import ACTION_MODES, action_dim
from lerobot_grasp.envs.scene import JOINT_ACC_LIMIT, JOINT_JERK_LIMIT, JOINT_VEL_LIMIT

SEQUENCES = ("uniform", "bang", "square2", "square6")


def action(kind: str, rs, t: int, n: int, dim: int) -> np.ndarray:
    if kind == "uniform":
        return rs.uniform(-1, 1, (n, dim))
    if kind == "bang":
        return np.where(rs.uniform(size=(n, dim)) < 0.5, -1.0, 1.0)
    period = int(kind[6:])
    return np.full((n, dim), 1.0 if (t // period) % 2 == 0 else -1.0)


def _env(mode: str, n: int, contacts: bool):
    """``n`` level-3 GraspCube envs in ``mode``; ``contacts=False``: the robot collides with nothing."""
    env = gym.make_vec("lerobot_grasp/GraspCube-v0", num_envs=n, vectorization_mode="vector_entry_point",
                       action_mode=mode, autoreset=False, curriculum_level=3)
    if not contacts:
        sim, m = env.sim, env.sim.model
        robot = [g for g in range(m.ngeom) if m.body_rootid[m.geom_bodyid[g]] == m.body("link0").id]
        sim.expand("geom_contype")[:, robot] = 0
        sim.expand("geom_conaffinity")[:, robot] = 0
    return env


def probe(mode: str, kind: str, n: int, steps: int, contacts: bool, seed: int = 0) -> dict:
    env = _env(mode, n, contacts)
    sim, ctl = env.sim, env.controller
    dt = sim.model.opt.timestep
    peak = {"vel": np.zeros(7), "acc": np.zeros(7), "jerk": np.zeros(7)}
    prev = {"v": None, "a": None}

    def step(ids=None):
        for _ in range(sim.frame_skip):
            sim.batch.step(ids, nstep=1, stage=mujoco.mjtStage.mjSTAGE_VEL)
            v = sim.qvel[:, ctl.arm_dadr].copy()
            np.maximum(peak["vel"], np.abs(v).max(0), out=peak["vel"])
            if prev["v"] is not None:
                a = (v - prev["v"]) / dt
                np.maximum(peak["acc"], np.abs(a).max(0), out=peak["acc"])
                if prev["a"] is not None:
                    np.maximum(peak["jerk"], np.abs(a - prev["a"]).max(0) / dt, out=peak["jerk"])
                prev["a"] = a
            prev["v"] = v

    sim.step = step
    env.reset(seed=seed)
    rs = np.random.default_rng(seed)
    for t in range(steps):
        _o, _r, term, trunc, _i = env.step(action(kind, rs, t, n, action_dim(mode)).astype(np.float32))
        if np.any(term | trunc):
            break
    env.close()
    return {"vel": (peak["vel"] / JOINT_VEL_LIMIT).tolist(), "acc": (peak["acc"] / JOINT_ACC_LIMIT).tolist(),
            "jerk": (peak["jerk"] / JOINT_JERK_LIMIT).tolist()}


def substep_profile(mode: str, n: int = 16, steps: int = 120, seed: int = 0) -> None:
    """Where in the control step the free-motion accelerations peak: per substep, the peak and
    the mean |acceleration| / limit of each joint (uniform random actions, robot contacts off)."""
    env = _env(mode, n, contacts=False)
    sim, ctl = env.sim, env.controller
    dt, rec, prev, spikes = sim.model.opt.timestep, {k: [] for k in range(sim.frame_skip)}, [None], []

    def step(ids=None):
        for k in range(sim.frame_skip):
            sim.batch.step(ids, nstep=1, stage=mujoco.mjtStage.mjSTAGE_VEL)
            v = sim.qvel[:, ctl.arm_dadr].copy()
            if prev[0] is not None:
                a = np.abs((v - prev[0]) / dt) / JOINT_ACC_LIMIT
                rec[k].append(a)
                for e, j in zip(*np.nonzero(a > 2.0)):  # joint, setpoint, joint velocity, setpoint velocity
                    spikes.append((j + 1, sim.act[e, j], v[e, j], sim.ctrl[e, j]))
            prev[0] = v

    sim.step = step
    env.reset(seed=seed)
    rs = np.random.default_rng(seed)
    for t in range(steps):
        env.step(action("uniform", rs, t, n, action_dim(mode)).astype(np.float32))
    env.close()
    for k, a in rec.items():
        a = np.array(a)
        print(f"{mode} substep {k}: peak acc/limit per joint {np.round(a.max((0, 1)), 2)}, mean {np.round(a.mean((0, 1)), 2)}")
    if spikes:
        sp = np.array(spikes)
        print(f"{len(sp)} samples over 2x: joints {sorted(set(sp[:, 0].astype(int).tolist()))}, setpoint "
              f"{sp[:, 1].min():.2f}..{sp[:, 1].max():.2f} rad, joint velocity {sp[:, 2].min():.2f}..{sp[:, 2].max():.2f}, "
              f"setpoint velocity {sp[:, 3].min():.2f}..{sp[:, 3].max():.2f} rad/s")


def main() -> None:
    p = parser(__doc__)
    p.add_argument("--envs", type=int, default=64)
    p.add_argument("--steps", type=int, default=120)
    p.add_argument("--substep-profile", metavar="MODE", default=None,
                   help="only print where in the control step MODE's accelerations peak")
    args = p.parse_args()
    if args.substep_profile:
        substep_profile(args.substep_profile)
        return
    rows = []
    print(f"{'mode':17s} {'sequence':9s} {'contacts':8s} {'vel/limit':>9s} {'acc/limit':>9s} {'jerk/limit':>10s}")
    for mode in ACTION_MODES:
        for kind in SEQUENCES:
            for contacts in (True, False):
                r = probe(mode, kind, args.envs, args.steps, contacts)
                rows.append({"mode": mode, "sequence": kind, "contacts": contacts, **r})
                print(f"{mode:17s} {kind:9s} {'on' if contacts else 'off':8s} {max(r['vel']):9.3f} {max(r['acc']):9.2f} "
                      f"{max(r['jerk']):10.2f}", flush=True)
    if args.json:
        write_json(args.json, {"envs": args.envs, "steps": args.steps, "rows": rows})


if __name__ == "__main__":
    main()
