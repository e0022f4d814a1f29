"""The simulated Panda moves within the real arm's published limits.

Joint velocities are sampled at *every physics step* (the env's control step runs ``frame_skip``
physics steps; here they are stepped one at a time, which is bit-identical), under random and
adversarial action sequences in every action mode, with all contacts on (table, cube,
distractors).  Limits: Franka "limits for Panda" (2.175 rad/s joints 1-4, 2.61 rad/s joints 5-7;
acceleration 15 / 7.5 / 10 / 12.5 / 15 / 20 / 20 rad/s^2).
"""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import lerobot_grasp.plugin  # noqa: F401
from lerobot_grasp.envs.robot import ACTION_MODES, action_dim
from lerobot_grasp.envs.scene import FLOOR_Z, JOINT_ACC_LIMIT, JOINT_VEL_LIMIT

N_ENVS, STEPS = 32, 100


def _sequence(kind: str, rs: np.random.Generator, t: int, n: int, dim: int) -> np.ndarray:
    if kind == "uniform":
        return rs.uniform(-1, 1, (n, dim))
    if kind == "bang":  # full-scale, random sign per joint and step
        return np.where(rs.uniform(size=(n, dim)) < 0.5, -1.0, 1.0)
    if kind == "square":  # full-scale reversals every 3 control steps, per env phase
        phase = (t + np.arange(n)[:, None]) // 3 % 2
        return np.broadcast_to(np.where(phase == 0, 1.0, -1.0), (n, dim)).copy()
    raise ValueError(kind)


def _run(mode: str, kind: str, seed: int = 0, task: str = "GraspCube", robot_contacts: bool = True):
    env = gym.make_vec(f"lerobot_grasp/{task}-v0", num_envs=N_ENVS, vectorization_mode="vector_entry_point",
                       action_mode=mode, autoreset=False, curriculum_level=3 if task == "GraspCube" else 2)
    sim, ctl = env.sim, env.controller
    if not robot_contacts:  # free motion: the robot passes through table and objects
        m = sim.model
        robot = [g for g in range(m.ngeom) if m.body_rootid[m.geom_bodyid[g]] == m.body("link0").id]
        sim.expand("geom_contype")[:, robot] = 0
        sim.expand("geom_conaffinity")[:, robot] = 0
    dt = sim.model.opt.timestep
    peak_v, peak_a, prev = np.zeros(7), np.zeros(7), None

    def step_one_by_one(ids=None):
        nonlocal prev
        for _ in range(sim.frame_skip):
            sim.batch.step(ids, nstep=1, stage=mujoco.mjtStage.mjSTAGE_VEL)
            v = sim.qvel[:, ctl.arm_dadr].copy()
            np.maximum(peak_v, np.abs(v).max(axis=0), out=peak_v)
            if prev is not None:
                np.maximum(peak_a, np.abs(v - prev).max(axis=0) / dt, out=peak_a)
            prev = v

    sim.step = step_one_by_one
    env.reset(seed=seed)
    rs = np.random.default_rng(seed)
    for t in range(STEPS):
        _o, _r, term, trunc, _i = env.step(_sequence(kind, rs, t, N_ENVS, action_dim(mode)).astype(np.float32))
        if np.any(term | trunc):
            break
    env.close()
    return peak_v / JOINT_VEL_LIMIT, peak_a / JOINT_ACC_LIMIT


@pytest.mark.parametrize("mode", ACTION_MODES)
@pytest.mark.parametrize("kind", ["uniform", "bang", "square"])
def test_joint_speeds_within_published_limits_at_every_physics_step(mode, kind):
    ratio_v, _ = _run(mode, kind)  # all contacts on
    assert ratio_v.max() < 1.0, f"{mode}/{kind}: joint speed reached {np.round(ratio_v, 3)} x the limit"


@pytest.mark.parametrize("mode", ["joint_pos", "ee_delta_pos_yaw"])
@pytest.mark.parametrize("kind", ["uniform", "bang"])
def test_free_motion_accelerations_bounded(mode, kind):
    """Accelerations in free motion (impacts aside): within the datasheet in the Cartesian modes;
    joint-space bang-bang on the 7-joint chain within a few times it (coupling through the mass
    matrix; docs/GRASP_CUBE.md "Joint limits")."""
    ratio_v, ratio_a = _run(mode, kind, robot_contacts=False)
    assert ratio_v.max() < 1.0
    bound = 1.5 if mode.startswith("ee_") else 6.0
    assert ratio_a.max() < bound, f"{mode}/{kind}: joint acceleration reached {np.round(ratio_a, 2)} x the limit"


def test_stack_task_joint_speeds_within_limits():
    ratio_v, _ = _run("joint_pos", "bang", seed=3, task="StackBlocks")
    assert ratio_v.max() < 1.0


def test_stepping_one_physics_step_at_a_time_is_the_same_physics():
    """The probe above steps substeps one by one: that is the env's own trajectory."""
    out = []
    for one_by_one in (False, True):
        env = gym.make_vec("lerobot_grasp/GraspCube-v0", num_envs=4, vectorization_mode="vector_entry_point",
                           action_mode="joint_pos", autoreset=False)
        sim = env.sim
        if one_by_one:
            sim.step = lambda ids=None: [sim.batch.step(ids, nstep=1, stage=mujoco.mjtStage.mjSTAGE_VEL) for _ in range(sim.frame_skip)]
        env.reset(seed=5)
        rs = np.random.default_rng(5)
        for _ in range(20):
            env.step(rs.uniform(-1, 1, (4, 8)).astype(np.float32))
        out.append(sim.qpos.copy())
        env.close()
    np.testing.assert_array_equal(out[0], out[1])


def test_profile_velocity_limits_and_braking():
    from lerobot_grasp.envs.robot import profile_velocity

    rs = np.random.default_rng(0)
    v_max, a_max, dt = np.full(7, 2.0), np.full(7, 10.0), 0.04
    v = np.zeros((64, 7))
    for _ in range(200):
        v_new = profile_velocity(rs.uniform(-1, 1, (64, 7)), v, v_max, a_max, dt, brake=True)
        assert np.all(np.abs(v_new) <= v_max + 1e-12)
        assert np.all(np.abs(v_new - v) <= a_max * dt + 1e-12)
        v = v_new
    # Braking: from full speed towards a target 0.3 rad ahead, the setpoint stops on it.
    pos, v, goal = np.zeros((1, 7)), np.full((1, 7), 2.0), 0.3
    for _ in range(100):
        v = profile_velocity(goal - pos, v, v_max, a_max, dt, brake=True)
        pos = pos + v * dt
        assert np.all(pos <= goal + 0.15)  # the braking distance from 2 rad/s at 10 rad/s^2 is 0.2 rad
    np.testing.assert_allclose(pos, goal, atol=1e-9)


def test_setpoint_velocity_and_acceleration_limits_are_enforced():
    env = gym.make_vec("lerobot_grasp/GraspCube-v0", num_envs=8, vectorization_mode="vector_entry_point",
                       action_mode="ee_delta_pos_yaw", autoreset=False)
    ctl = env.controller
    env.reset(seed=0)
    rs = np.random.default_rng(0)
    prev_v = ctl.arm_vel.copy()
    free = []
    for _ in range(60):
        env.step(np.where(rs.uniform(size=(8, 5)) < 0.5, -1.0, 1.0).astype(np.float32))
        assert np.all(np.abs(ctl.arm_vel) <= ctl.v_max + 1e-9)
        free.append(np.all(np.abs(ctl.arm_vel - prev_v) <= ctl.a_max * ctl.control_dt + 1e-9, axis=1))
        prev_v = ctl.arm_vel.copy()
    assert np.mean(free) > 0.8, np.mean(free)  # only the lead cap may stop a setpoint harder
    env.close()


def test_joint_pos_target_reached_without_overshoot():
    """An absolute target is approached under the limits and braked into, not overshot."""
    env = gym.make_vec("lerobot_grasp/GraspCube-v0", num_envs=1, vectorization_mode="vector_entry_point",
                       action_mode="joint_pos", autoreset=False)
    ctl = env.controller
    env.reset(seed=0)
    start = ctl.arm_target[0].copy()
    goal = start.copy()
    goal[0] += 1.0  # 1 rad on joint 1
    from lerobot_grasp.envs.robot import gripper_to_action, normalize_joint_pos

    action = np.concatenate([normalize_joint_pos(goal), gripper_to_action(np.array([0.04]))])[None].astype(np.float32)
    traj = []
    for _ in range(40):
        env.step(action)
        traj.append(ctl.arm_target[0, 0])
    traj = np.array(traj)
    assert abs(traj[-1] - goal[0]) < 1e-6
    assert traj.max() <= goal[0] + 2e-3  # braked into (discrete braking curve: < 2 mrad past it)
    env.close()


def test_objects_knocked_off_the_table_land_on_the_floor():
    env = gym.make_vec("lerobot_grasp/GraspCube-v0", num_envs=1, vectorization_mode="vector_entry_point", autoreset=False)
    env.reset(seed=0)
    task = env._task
    sim = env.sim
    sim.qpos[0, task.cube_qadr : task.cube_qadr + 3] = (0.5, 0.9, 0.1)  # beside the table
    sim.forward()
    for _ in range(100):  # 4 s, without the env's termination
        sim.step()
    z = task.cube_pos()[0, 2]
    assert abs(z - (FLOOR_Z + task.cube_half[0])) < 5e-3, f"cube at z={z:.3f}, floor at {FLOOR_Z}"
    env.close()


def test_table_wall_kinematics_match_mujoco():
    """TableWall's lowest robot point = MuJoCo's own kinematics (random configurations)."""
    from lerobot_grasp.envs.scene import JOINT_LOWER, JOINT_UPPER, build_model
    from lerobot_grasp.envs.table_wall import TableWall
    from lerobot_grasp.envs.tasks.grasp_cube import GraspCubeConfig, GraspCubeTask

    m = build_model(GraspCubeTask(GraspCubeConfig()).scene)
    d = mujoco.MjData(m)
    wall = TableWall(m)
    rs = np.random.default_rng(0)
    q = JOINT_LOWER + (JOINT_UPPER - JOINT_LOWER) * rs.uniform(size=(50, 7))
    f = rs.uniform(0, 0.04, 50)
    low = wall.lowest(q, f)
    # link1 (and the base) cannot reach the table: the wall ignores them
    robot = [g for g in range(m.ngeom) if m.body("link2").id <= m.geom_bodyid[g] <= m.body("right_finger").id]
    for i in range(50):
        d.qpos[:7], d.qpos[7:9] = q[i], f[i]
        mujoco.mj_kinematics(m, d)
        ref = []
        for g in robot:
            rot, c, size = d.geom_xmat[g].reshape(3, 3), d.geom_xpos[g], m.geom_size[g]
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
                ref.append(c[2] - abs(rot[2, 2]) * size[1] - size[0])
            else:
                ref.append(c[2] - np.abs(rot[2, :]) @ size)
        assert abs(low[i] - min(ref)) < 1e-9
    assert (low < 0).any() and (low > 0).any()  # the sample covers both sides of the table top
