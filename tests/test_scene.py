"""The Panda model: kinematics from the DH table, limits, and contact physics that grasps."""

import math

import mujoco
import numpy as np

from lerobot_grasp.envs.scene import (
    HOME_QPOS,
    JOINT_LOWER,
    JOINT_TORQUE_LIMIT,
    JOINT_UPPER,
    PANDA_DH,
    TCP_OFFSET,
    ObjectSpec,
    SceneSpec,
    build_model,
)
from lerobot_grasp.policies.experts.ik import BatchedIK


def dh_fk(q):
    """Reference forward kinematics straight from the modified-DH table (Craig convention)."""
    t = np.eye(4)
    for i, (a, d, alpha) in enumerate(PANDA_DH):
        theta = q[i] if i < 7 else 0.0
        ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
        t = t @ np.array(
            [[ct, -st, 0, a], [st * ca, ct * ca, -sa, -d * sa], [st * sa, ct * sa, ca, d * ca], [0, 0, 0, 1]]
        )
    return t


def test_tcp_matches_dh_table(rng):
    m = build_model(SceneSpec(objects=[ObjectSpec("cube")]))
    d = mujoco.MjData(m)
    for _ in range(20):
        q = rng.uniform(JOINT_LOWER, JOINT_UPPER)
        d.qpos[:7] = q
        mujoco.mj_kinematics(m, d)
        flange = dh_fk(q)
        tcp = flange[:3, 3] + flange[:3, 2] * TCP_OFFSET
        np.testing.assert_allclose(d.site("tcp").xpos, tcp, atol=1e-9)
        np.testing.assert_allclose(d.body("link7").xmat.reshape(3, 3), dh_fk(q)[:3, :3], atol=1e-9)


def test_limits_and_actuators_follow_published_values():
    m = build_model(SceneSpec(objects=[ObjectSpec("cube")]))
    for j in range(7):
        np.testing.assert_allclose(m.jnt_range[j], [JOINT_LOWER[j], JOINT_UPPER[j]])
        np.testing.assert_allclose(m.actuator_forcerange[j], [-JOINT_TORQUE_LIMIT[j], JOINT_TORQUE_LIMIT[j]])
    np.testing.assert_allclose(m.jnt_range[m.joint("finger_joint1").id], [0.0, 0.04])
    assert m.nu == 8
    assert set(m.camera(i).name for i in range(m.ncam)) == {"front", "wrist"}


def _grasp_model(mass):
    m = build_model(SceneSpec(objects=[ObjectSpec("cube", mass=mass, park_pos=(0.5, 0.0, 0.025))]))
    return m, mujoco.MjData(m)


def test_cube_at_rest_stays_put():
    m, d = _grasp_model(0.1)
    d.qpos[:7] = HOME_QPOS
    d.act[:7] = HOME_QPOS  # integrated servo setpoints; ctrl[:7] = setpoint velocity = 0
    d.ctrl[7] = 0.04
    mujoco.mj_forward(m, d)
    start = d.body("cube").xpos.copy()
    for _ in range(int(10.0 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    assert np.linalg.norm(d.body("cube").xpos - start) < 1e-3


def test_closed_grasp_holds_heavy_cube_for_10s():
    m, d = _grasp_model(0.2)
    ik = BatchedIK()
    _, rot = ik.tcp_pose(HOME_QPOS[None])
    q = ik.solve(HOME_QPOS[None], np.array([[0.5, 0.0, 0.025]]), rot)[0]
    lift = [ik.solve(q[None], np.array([[0.5, 0.0, 0.025 + 0.25 * k / 50]]), rot)[0] for k in range(51)]
    d.qpos[:7] = q
    d.qpos[7:9] = 0.04
    d.act[:7] = q
    d.ctrl[7] = 0.0  # close
    mujoco.mj_forward(m, d)
    for _ in range(100):
        mujoco.mj_step(m, d)
    for k in range(50):  # lift 25 cm in 2.5 s
        d.ctrl[:7] = (lift[k + 1] - lift[k]) / (10 * m.opt.timestep)  # setpoint velocity
        for j in range(10):
            mujoco.mj_step(m, d)
    d.ctrl[:7] = 0.0
    rel0 = d.body("cube").xpos - d.site("tcp").xpos
    assert d.body("cube").xpos[2] > 0.2, "cube was not lifted"
    for _ in range(int(10.0 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    rel1 = d.body("cube").xpos - d.site("tcp").xpos
    slip = np.linalg.norm(rel1 - rel0)
    assert slip < 5e-3, f"cube slipped {slip * 1000:.1f} mm in 10 s"
