"""Physics cost per control step against contact quality: the physics levers of issue 14.

    python benchmarks/bench_physics.py [--envs 512] [--json OUT]

For each setting (physics step 0.005 s / 0.01 s, Newton iteration caps, elliptic cones) at
curriculum levels 0 and 3: env step time of ``--envs`` GraspCube envs on all cores (random
actions at 0.3 scale, median of 3 blocks of 24 steps, after 20 warm-up steps) and MuJoCo's mean
solver iterations and contact count; and the contact checks at that setting: a cube at rest on
the table for 10 s (drift), a 0.2 kg cube held 10 s after a 25 cm lift (slip), a cube hitting the
table at 4.4 m/s (lowest centre height; > 0 = no tunnelling) and the closed hand swept through the
cube at 0.9x the joint-1 limit (the cube is pushed, not passed through).
"""

from __future__ import annotations

import math
import os
import platform
import statistics
import time

import mujoco
import numpy as np
from _common import parser, write_json

import lerobot_grasp.envs.vector_env as ve
from lerobot_grasp.envs.scene import HOME_QPOS, ObjectSpec, SceneSpec, build_model
from lerobot_grasp.envs.tasks.grasp_cube import GraspCubeConfig, GraspCubeTask
from lerobot_grasp.envs.ik import BatchedIK

SETTINGS = {
    "dt0.005 (before)": {"dt": 0.005},
    "dt0.01 (now)": {"dt": 0.01},
    "dt0.01, iterations 5": {"dt": 0.01, "iterations": 5},
    "dt0.01, iterations 2, ls 5": {"dt": 0.01, "iterations": 2, "ls_iterations": 5},
    "dt0.01, elliptic cones": {"dt": 0.01, "cone": int(mujoco.mjtCone.mjCONE_ELLIPTIC)},
}


def _apply(m: mujoco.MjModel, s: dict) -> mujoco.MjModel:
    for k in ("iterations", "ls_iterations", "cone"):
        if k in s:
            setattr(m.opt, k, s[k])
    return m


def step_time(s: dict, level: int, n: int) -> dict:
    orig = ve.build_model
    ve.build_model = lambda scene: _apply(orig(scene), s)
    try:
        env = ve.ManipulationVectorEnv(GraspCubeTask, GraspCubeConfig(curriculum_level=level, physics_dt=s["dt"]),
                                       num_envs=n, render_mode=None)
    finally:
        ve.build_model = orig
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    acts = [0.3 * rng.uniform(-1, 1, (n,) + env.single_action_space.shape).astype(np.float32) for _ in range(8)]
    for i in range(20):
        env.step(acts[i % 8])
    blocks = []
    for _ in range(3):
        t = time.perf_counter()
        for i in range(24):
            env.step(acts[i % 8])
        blocks.append((time.perf_counter() - t) / 24)
    dt = statistics.median(blocks)
    env.close()
    return {"env_step_ms": 1e3 * dt, "us_per_env_step": 1e6 * dt / n, "control_steps_per_s": n / dt}


def _grasp_model(s: dict, mass: float):
    m = _apply(build_model(SceneSpec(objects=[ObjectSpec("cube", mass=mass, park_pos=(0.5, 0.0, 0.025))],
                                     timestep=s["dt"])), s)
    return m, mujoco.MjData(m)


def contact_checks(s: dict) -> dict:
    out = {}
    m, d = _grasp_model(s, 0.1)  # at rest
    d.qpos[:7] = d.act[:7] = HOME_QPOS
    d.ctrl[7] = 0.04
    mujoco.mj_forward(m, d)
    p0 = d.body("cube").xpos.copy()
    for _ in range(int(10 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    out["rest_drift_mm"] = 1e3 * float(np.linalg.norm(d.body("cube").xpos - p0))

    m, d = _grasp_model(s, 0.2)  # grasp, lift, hold
    ik = BatchedIK()
    _, rot = ik.tcp_pose(HOME_QPOS[None])
    q = ik.solve(HOME_QPOS[None], np.array([[0.5, 0.0, 0.025]]), rot)[0]
    lift = [ik.solve(q[None], np.array([[0.5, 0.0, 0.025 + 0.25 * k / 50]]), rot)[0] for k in range(51)]
    d.qpos[:7] = d.act[:7] = q
    d.qpos[7:9] = 0.04
    mujoco.mj_forward(m, d)
    for _ in range(int(0.5 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    per = int(round(0.05 / m.opt.timestep))
    for k in range(50):
        d.ctrl[:7] = (lift[k + 1] - lift[k]) / 0.05
        for _ in range(per):
            mujoco.mj_step(m, d)
    d.ctrl[:7] = 0.0
    rel0 = d.body("cube").xpos - d.site("tcp").xpos
    lifted = float(d.body("cube").xpos[2])
    for _ in range(int(10 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    out["lifted_z_m"] = lifted
    out["hold_slip_mm"] = 1e3 * float(np.linalg.norm(d.body("cube").xpos - d.site("tcp").xpos - rel0))

    m, d = _grasp_model(s, 0.1)  # drop onto the table
    d.qpos[:7] = d.act[:7] = HOME_QPOS
    adr = m.jnt_qposadr[m.body("cube").jntadr[0]]
    d.qpos[adr : adr + 3] = (0.5, 0.25, 0.625)
    d.qvel[m.jnt_dofadr[m.body("cube").jntadr[0]] + 2] = -3.0
    mujoco.mj_forward(m, d)
    zmin = np.inf
    for _ in range(int(2 / m.opt.timestep)):
        mujoco.mj_step(m, d)
        zmin = min(zmin, float(d.body("cube").xpos[2]))
    out["drop_min_centre_z_mm"] = 1e3 * zmin
    out["drop_rest_z_mm"] = 1e3 * float(d.body("cube").xpos[2])

    m, d = _grasp_model(s, 0.1)  # full-speed sweep of the closed hand through the cube
    yaw = -0.35
    q = ik.solve(HOME_QPOS[None], np.array([[0.5 * math.cos(yaw), 0.5 * math.sin(yaw), 0.03]]), rot)[0]
    d.qpos[:7] = d.act[:7] = q
    mujoco.mj_forward(m, d)
    for _ in range(int(0.5 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    start = d.body("cube").xpos.copy()
    d.ctrl[0] = 0.9 * 2.175
    for _ in range(int(0.4 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    d.ctrl[0] = 0.0
    for _ in range(int(1.0 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    out["sweep_push_mm"] = 1e3 * float(d.body("cube").xpos[1] - start[1])
    return out


def main() -> None:
    p = parser(__doc__)
    p.add_argument("--envs", type=int, default=512)
    args = p.parse_args()
    rows = {}
    for name, s in SETTINGS.items():
        row = {"setting": s, **contact_checks(s)}
        for level in (0, 3):
            row[f"level{level}"] = step_time(s, level, args.envs)
        rows[name] = row
        print(f"{name:28s} level0 {row['level0']['us_per_env_step']:6.1f} us/env-step  level3 "
              f"{row['level3']['us_per_env_step']:6.1f}  | rest {row['rest_drift_mm']:.3f} mm, slip "
              f"{row['hold_slip_mm']:.2f} mm, drop min z {row['drop_min_centre_z_mm']:.1f} mm, sweep push "
              f"{row['sweep_push_mm']:.0f} mm", flush=True)
    base = rows["dt0.005 (before)"]
    for r in rows.values():
        for level in (0, 3):
            r[f"level{level}"]["time_ratio_vs_dt0.005"] = r[f"level{level}"]["us_per_env_step"] / base[f"level{level}"]["us_per_env_step"]
    report = {"machine": f"{platform.node()} ({os.cpu_count()} cores)", "envs": args.envs, "rows": rows}
    write_json(args.json, report)


if __name__ == "__main__":
    main()
