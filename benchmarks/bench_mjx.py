"""GPU physics: MJX (JAX) on the GraspCube scene vs the CPU thread-pool engine, same machine.

    python benchmarks/bench_mjx.py [--num-envs 1024 4096 16384] [--json OUT]

Steps the same MJCF (physics only: sensors stripped, MJX does not implement contact sensors;
cylinders replaced by boxes, MJX has no cylinder-box collision)
with ``jax.vmap(mjx.step)`` inside a ``lax.scan`` of ``frame_skip`` substeps, jitted, from the
same initial state (cube on the table, robot at home, the arm servoing to a fixed target).
Reports physics steps/s after compilation, and the compile time.
"""

from __future__ import annotations

import json
import re
import time

import numpy as np
from _common import parser, write_json


def main() -> None:
    p = parser(__doc__)
    p.add_argument("--num-envs", type=int, nargs="+", default=[1024, 4096, 16384])
    p.add_argument("--level", type=int, default=0, help="0: parked distractors removed from the scene; 3: five on the table")
    p.add_argument("--steps", type=int, default=20, help="env steps per timing")
    args = p.parse_args()

    import jax
    import jax.numpy as jnp
    import mujoco
    from mujoco import mjx

    from lerobot_grasp.envs.scene import HOME_QPOS, build_scene_xml
    from lerobot_grasp.envs.tasks.grasp_cube import GraspCubeConfig, GraspCubeTask, default_levels

    if args.level == 3:
        cfg = GraspCubeConfig(curriculum_level=3)
    else:  # no distractor bodies at all (MJX cannot park them per env)
        cfg = GraspCubeConfig(curriculum_level=0, max_distractors=0, levels=default_levels()[:1])
    task = GraspCubeTask(cfg)
    xml = re.sub(r"<sensor>.*?</sensor>", "", build_scene_xml(task.scene), flags=re.S)
    # MJX implements no cylinder-box collisions: the cylinder distractors become boxes.
    xml = re.sub(r'type="cylinder" size="([0-9.]+) ([0-9.]+)"', r'type="box" size="\1 \1 \2"', xml)
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    data.qpos[:7] = HOME_QPOS
    data.qpos[7:9] = 0.04
    data.ctrl[:7] = HOME_QPOS
    data.ctrl[7] = 0.04
    if args.level == 3:  # put the distractors on the table in a row in front of the cube
        for k in range(5):
            adr = model.jnt_qposadr[model.joint(f"distractor{k}_joint").id]
            data.qpos[adr : adr + 3] = [0.35 + 0.07 * k, 0.18, 0.03]
    mujoco.mj_forward(model, data)
    mx = mjx.put_model(model)
    frame_skip = cfg.frame_skip
    results = {"device": str(jax.devices()[0]), "jax": jax.__version__, "mujoco": mujoco.__version__,
               "level": args.level, "frame_skip": frame_skip, "rows": []}

    def env_step(d):
        def sub(d, _):
            return mjx.step(mx, d), None

        d, _ = jax.lax.scan(sub, d, None, length=frame_skip)
        return d

    step = jax.jit(jax.vmap(env_step))
    for n in args.num_envs:
        d0 = mjx.put_data(model, data)
        batch = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (n, *x.shape)), d0)
        t0 = time.perf_counter()
        batch = step(batch)
        jax.block_until_ready(batch)
        compile_s = time.perf_counter() - t0
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            for _ in range(args.steps):
                batch = step(batch)
            jax.block_until_ready(batch)
            times.append(time.perf_counter() - t0)
        med = float(np.median(times))
        ok = bool(np.isfinite(np.asarray(batch.qpos)).all())
        row = {"num_envs": n, "compile_s": compile_s, "env_steps_per_s": n * args.steps / med,
               "physics_steps_per_s": n * args.steps * frame_skip / med, "finite": ok,
               "cube_z_mean": float(np.asarray(batch.qpos[:, 9 + 2]).mean())}
        results["rows"].append(row)
        print(json.dumps(row), flush=True)
    write_json(args.json, results)


if __name__ == "__main__":
    main()
