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
from lerobot_grasp.envs.ik import BatchedIK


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


def test_the_env_physics_step_is_the_scene_default():
    from lerobot_grasp.envs.scene import PHYSICS_DT
    from lerobot_grasp.envs.tasks.grasp_cube import GraspCubeConfig
    from lerobot_grasp.envs.tasks.stack_blocks import StackBlocksConfig

    # the contact tests in this file run at SceneSpec's default step: it must be the envs' step
    assert SceneSpec().timestep == GraspCubeConfig().physics_dt == StackBlocksConfig().physics_dt == PHYSICS_DT


def test_dropped_cube_does_not_tunnel_through_the_table():
    m, d = _grasp_model(0.1)
    d.qpos[:7] = HOME_QPOS
    d.act[:7] = HOME_QPOS
    cube = m.body("cube").jntadr[0]
    d.qpos[m.jnt_qposadr[cube] : m.jnt_qposadr[cube] + 3] = (0.5, 0.25, 0.025 + 0.6)  # off the arm's path
    d.qvel[m.jnt_dofadr[cube] + 2] = -3.0  # 6.9 cm per physics step on impact (~4.4 m/s)
    mujoco.mj_forward(m, d)
    zmin = np.inf
    for _ in range(int(2.0 / m.opt.timestep)):
        mujoco.mj_step(m, d)
        zmin = min(zmin, d.body("cube").xpos[2])
    z = d.body("cube").xpos[2]
    assert abs(z - 0.025) < 2e-3, f"cube came to rest at z={z:.4f} (table top at 0, half-size 0.025)"
    assert zmin > 0.0, f"cube centre went {-zmin * 1000:.1f} mm below the table top"


def test_a_full_speed_sweep_of_the_closed_hand_pushes_the_cube_away():
    """No tunnelling: the hand at 0.9x the joint-1 limit (~1 m/s at the TCP) hits the cube."""
    m, d = _grasp_model(0.1)
    ik = BatchedIK()
    _, rot = ik.tcp_pose(HOME_QPOS[None])
    yaw = -0.35  # start beside the cube (y ~ -0.18 m), TCP at the cube's centre height
    q = ik.solve(HOME_QPOS[None], np.array([[0.5 * math.cos(yaw), 0.5 * math.sin(yaw), 0.03]]), rot)[0]
    d.qpos[:7] = q
    d.act[:7] = q
    d.ctrl[7] = 0.0  # fingers closed: a solid 2 cm wide block, the cube cannot pass between them
    mujoco.mj_forward(m, d)
    for _ in range(int(0.5 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    start = d.body("cube").xpos.copy()
    assert np.linalg.norm(start[:2] - (0.5, 0.0)) < 2e-3, "the cube was disturbed before the sweep"
    d.ctrl[0] = 0.9 * 2.175
    for _ in range(int(0.4 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    d.ctrl[0] = 0.0
    for _ in range(int(1.0 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    moved = d.body("cube").xpos - start
    assert moved[1] > 0.03, f"the hand swept through the cube's place but it moved only {moved * 1000} mm"
    assert d.body("cube").xpos[2] > 0.0, "the cube was pushed into the table"
