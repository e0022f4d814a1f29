"""GraspCube-v0: gymnasium contract, determinism, reward terms, curriculum and bad input."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from conftest import make_single, make_vec
from lerobot_grasp.envs.robot import normalize_joint_pos
from lerobot_grasp.envs.scene import HOME_QPOS
from lerobot_grasp.envs.tasks.grasp_cube import GraspCubeConfig, default_levels
from lerobot_grasp.policies.experts.grasp_cube_expert import GraspCubeExpert

HOLD = np.r_[normalize_joint_pos(HOME_QPOS), 1.0]


def test_gymnasium_env_checker():
    env = gym.make("lerobot_grasp/GraspCube-v0")
    check_env(env.unwrapped, skip_render_check=False)
    assert env.unwrapped.metadata["render_fps"] == 25
    assert env.unwrapped.task_description and env.unwrapped.task == "GraspCube"
    frame = env.unwrapped.render()
    assert frame.dtype == np.uint8 and frame.shape == (480, 640, 3)
    env.close()


def test_observation_layout_and_pixels():
    env = make_single(curriculum_level=2)
    obs, _ = env.reset(seed=3)
    assert obs["agent_pos"].shape == (29,) and obs["environment_state"].shape == (10,)
    np.testing.assert_allclose(obs["agent_pos"][:7], HOME_QPOS, atol=1e-12)
    np.testing.assert_allclose(obs["agent_pos"][14], 0.08)  # gripper open
    cube = obs["environment_state"][:3]
    assert abs(cube[2] - 0.025) < 1e-9
    env_pix = gym.make("lerobot_grasp/GraspCube-v0", obs_type="pixels_state", image_size=(64, 64))
    obs, _ = env_pix.reset(seed=0)
    for cam in ("front", "wrist"):
        img = obs["pixels"][cam]
        assert img.shape == (64, 64, 3) and img.dtype == np.uint8 and img.std() > 5
    env_pix.close()


def test_same_seed_same_trajectory(rng):
    actions = rng.uniform(-1, 1, size=(40, 8))
    runs = []
    for _ in range(2):
        env = make_single(curriculum_level=3)
        obs, _ = env.reset(seed=123)
        traj = [obs["environment_state"]]
        for a in actions:
            obs, *_ = env.step(a)
            traj.append(np.r_[obs["agent_pos"], obs["environment_state"]])
        runs.append(np.concatenate(traj))
    np.testing.assert_array_equal(runs[0], runs[1])
    other = make_single(curriculum_level=3)
    obs, _ = other.reset(seed=124)
    assert not np.allclose(obs["environment_state"], runs[0][:10])


def test_reward_terms_respond_to_what_they_measure():
    env = make_single(curriculum_level=0)
    obs, _ = env.reset(seed=0)
    expert = GraspCubeExpert()
    log = []
    for _ in range(110):
        a = expert.act(obs["agent_pos"][None], obs["environment_state"][None])[0]
        obs, r, term, trunc, info = env.step(a)
        log.append(info)
    approach = np.array([i["reward_approach"] for i in log])
    dist = np.array([i["tcp_to_object"] for i in log])
    grasped = np.array([i["is_grasped"] for i in log])
    height = np.array([i["object_height"] for i in log])
    # Approach rises as the hand nears the cube.
    first_grasp = int(np.argmax(grasped))
    assert dist[0] > 0.2 and dist[first_grasp] < 0.03
    assert approach[first_grasp] > approach[0] + 0.5
    assert np.all(np.diff(approach[:first_grasp]) > -0.05)
    # Grasp needs finger contact: zero before the fingers touch, positive once grasped.
    grasp = np.array([i["reward_grasp"] for i in log])
    assert np.all(grasp[: max(first_grasp - 3, 1)] == 0) and grasp[first_grasp] > 0
    # Lift grows with height while grasped; hold only above the hold height.
    lift = np.array([i["reward_lift"] for i in log])
    hold = np.array([i["reward_hold"] for i in log])
    assert lift.max() > 0.1 and np.all(lift[~grasped] == 0)
    assert np.all(hold[height <= 0.2] == 0) and hold.max() == 5.0
    assert log[-1]["is_success"] and log[-1]["is_lifted"]
    # Success is latched and agrees with the definition.
    held = np.array([i["is_held"] for i in log])
    run = 0
    for k, h in enumerate(held):
        run = run + 1 if h else 0
        if run >= 10:
            assert log[k]["is_success"]
            break


def test_open_gripper_touching_cube_is_not_a_grasp():
    """Pushing the cube with an open hand gives approach reward but no grasp."""
    env = make_single(curriculum_level=0)
    obs, _ = env.reset(seed=0)
    for _ in range(60):
        obs, r, term, trunc, info = env.step(HOLD)
        assert not info["is_grasped"] and info["reward_grasp"] == 0.0


def test_curriculum_levels_change_the_reset_distribution():
    levels = default_levels()
    for level in range(4):
        env = make_vec(64, curriculum_level=level)
        obs, info = env.reset(seed=level)
        assert np.all(info["curriculum_level"] == level)
        xy = obs["environment_state"][:, :2] - np.array([0.5, 0.0])
        assert np.all(np.abs(xy) <= levels[level].pos_range + 1e-12)
        if level >= 1:
            assert np.abs(xy).max() > 0.5 * levels[level].pos_range
        quat = obs["environment_state"][:, 3:7]
        yaw_spread = np.abs(quat[:, 3]).max()
        assert (yaw_spread > 0.3) == (levels[level].rot_range > 0)
        on_table = env._task.distractor_qadr
        z = env.sim.qpos[:, on_table + 2]
        assert np.all((z > 0).sum(axis=1) == levels[level].num_distractors)
        env.close()


def test_curriculum_level_per_reset_option():
    env = make_single()
    _, info = env.reset(seed=0, options={"curriculum_level": 3})
    assert info["curriculum_level"] == 3
    z = env.vec.sim.qpos[0, env.vec._task.distractor_qadr + 2]
    assert np.all(z > 0)
    _, info = env.reset(seed=0, options={"curriculum_level": 0})
    assert info["curriculum_level"] == 0


def test_domain_randomisation_ranges():
    env = make_vec(64, randomization="train")
    env.reset(seed=0)
    half = env._task.cube_half
    assert 0.0225 <= half.min() and half.max() <= 0.0275 and half.std() > 1e-3
    mass = env._task.body_mass[:, env._task.cube_body]
    assert 0.075 - 1e-9 <= mass.min() and mass.max() <= 0.15 + 1e-9
    # The cube rests on the table whatever its size.
    z = env.sim.qpos[:, env._task.cube_qadr + 2]
    np.testing.assert_allclose(z, half)
    env.close()


@pytest.mark.parametrize(
    "bad, message",
    [
        (np.zeros(7), "shape"),
        (np.full(8, np.nan), "NaN"),
        (np.array([0, 0, 0, np.inf, 0, 0, 0, 0.0]), "NaN or inf"),
    ],
)
def test_bad_actions_are_refused(bad, message):
    env = make_single()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(bad)


def test_out_of_range_actions_are_clipped():
    env = make_single()
    env.reset(seed=0)
    obs, *_ = env.step(np.full(8, 5.0))
    np.testing.assert_allclose(obs["agent_pos"][-8:], 1.0)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"curriculum_level": 7}, "curriculum level"),
        ({"action_mode": "torque"}, "action_mode"),
        ({"randomization": "wild"}, "randomization"),
        ({"control_freq": 30.0}, "integer"),
        ({"cube_size": 0.2}, "cube_size"),
    ],
)
def test_invalid_config_is_rejected(kwargs, message):
    with pytest.raises(ValueError, match=message):
        GraspCubeConfig(**kwargs).validate()


def test_unknown_level_in_reset_options():
    env = make_single()
    with pytest.raises(ValueError, match="curriculum level"):
        env.reset(seed=0, options={"curriculum_level": 4})


def test_unknown_make_argument():
    with pytest.raises(TypeError, match="unknown argument"):
        gym.make("lerobot_grasp/GraspCube-v0", curiculum_level=1)


@pytest.mark.parametrize("mode, dim", [("joint_vel", 8), ("ee_delta", 7)])
def test_other_action_modes(mode, dim):
    env = make_single(action_mode=mode)
    obs, _ = env.reset(seed=0)
    assert env.action_space.shape == (dim,)
    tcp0 = obs["environment_state"][:3] - obs["environment_state"][7:10]
    a = np.zeros(dim)
    a[-1] = 1.0
    if mode == "ee_delta":
        a[2] = -1.0  # move down
    else:
        a[0] = 1.0  # rotate joint 1
    for _ in range(15):  # 0.6 s (acceleration-limited start, 0.1 s servo lag)
        obs, *_ = env.step(a)
    tcp1 = obs["environment_state"][:3] - obs["environment_state"][7:10]
    if mode == "ee_delta":
        assert tcp0[2] - tcp1[2] > 0.1 and np.linalg.norm(tcp1[:2] - tcp0[:2]) < 0.02
    else:
        assert obs["agent_pos"][0] > 0.3


def test_joint_targets_respect_velocity_limits():
    env = make_single()
    env.reset(seed=0)
    ctl = env.vec.controller
    prev = ctl.arm_target.copy()
    env.step(np.r_[np.ones(7), 1.0])
    assert np.all(np.abs(ctl.arm_target - prev) <= ctl.max_joint_step + 1e-12)


def test_pressing_on_top_of_the_cube_is_not_a_grasp():
    """Closed fingers pushed down onto the cube touch it with both pads, but do not squeeze it."""
    env = make_single(curriculum_level=0, action_mode="ee_delta_pos")
    obs, _ = env.reset(seed=0)
    task = env.vec._task
    max_contact = 0.0
    for _ in range(60):
        rel = obs["environment_state"][7:10]  # cube - TCP
        target = rel + np.array([0.0, 0.0, 0.02])  # aim 2 cm above the centre: pads land on the top face
        a = np.r_[np.clip(target / 0.02, -1, 1), -1.0]
        obs, r, term, trunc, info = env.step(a)
        f = env.vec.sim.sensordata[0, task.pad_force_idx].reshape(2, 3)
        max_contact = max(max_contact, float(np.linalg.norm(f, axis=1).min()))
        assert not info["is_grasped"] and info["reward_grasp"] == 0.0
    assert max_contact > 1.0, "the pads never pressed on the cube; the test did not test anything"
