"""The batched VectorEnv: equivalence with single envs, autoreset, curriculum, errors, shutdown."""

import gc

import gymnasium as gym
import numpy as np
import pytest

from conftest import make_single, make_vec


def test_make_vec_entry_point_exposes_model_and_frame_skip():
    env = gym.make_vec("lerobot_grasp/GraspCube-v0", num_envs=3, vectorization_mode="vector_entry_point")
    assert env.num_envs == 3
    assert env.unwrapped.frame_skip == 4
    assert env.unwrapped.model.nu == 8
    assert env.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    obs, _ = env.reset(seed=0)
    assert obs["agent_pos"].shape == (3, 29)
    env.close()


@pytest.mark.parametrize("level, randomization", [(3, "none"), (2, "train")])
def test_batched_equals_single_envs(rng, level, randomization):
    n, steps = 6, 40
    actions = rng.uniform(-1, 1, size=(steps, n, 8))
    vec = make_vec(n, curriculum_level=level, randomization=randomization, autoreset=False)
    obs, _ = vec.reset(seed=100)
    batched = [np.concatenate([obs["agent_pos"], obs["environment_state"]], axis=1)]
    rewards = []
    for a in actions:
        obs, r, *_ = vec.step(a)
        batched.append(np.concatenate([obs["agent_pos"], obs["environment_state"]], axis=1))
        rewards.append(r)
    batched = np.stack(batched)
    for i in range(n):
        env = make_single(curriculum_level=level, randomization=randomization)
        obs, _ = env.reset(seed=100 + i)
        single = [np.r_[obs["agent_pos"], obs["environment_state"]]]
        for t, a in enumerate(actions[:, i]):
            obs, r, *_ = env.step(a)
            single.append(np.r_[obs["agent_pos"], obs["environment_state"]])
            assert abs(r - rewards[t][i]) <= 1e-9
        np.testing.assert_allclose(np.stack(single), batched[:, i], atol=1e-9, rtol=0)
        env.close()
    vec.close()


def test_same_step_autoreset_and_final_info():
    env = make_vec(4, episode_length_s=0.4)  # 10 control steps
    obs, _ = env.reset(seed=0)
    hold = obs["agent_pos"][:, -8:].copy()
    first_cube = obs["environment_state"][:, :3].copy()
    for t in range(10):
        obs, r, term, trunc, info = env.step(hold)
    assert trunc.all() and not term.any()
    assert info["_final_obs"].all() and info["_final_info"].all()
    fi = info["final_info"]
    assert fi["is_success"].shape == (4,) and fi["_is_success"].all()
    assert info["final_obs"]["environment_state"].shape == (4, 10)
    # The returned observation starts the next episode: robot at home, a new cube position.
    assert not np.allclose(obs["environment_state"][:, :3], first_cube)
    np.testing.assert_allclose(obs["environment_state"][:, 2], 0.025)
    assert np.all(env.elapsed == 0) and np.all(env.episodes == 2)
    obs, r, term, trunc, info = env.step(hold)
    assert not trunc.any() and "final_info" not in info


def test_per_env_curriculum_levels():
    env = make_vec(4, episode_length_s=0.2)
    env.reset(seed=0)
    env.set_curriculum_level(np.array([0, 1, 2, 3]))
    hold = env.controller.last_action.copy()
    for _ in range(5):
        obs, r, term, trunc, info = env.step(hold)
    assert trunc.all()
    # info describes the finished episodes; the new ones run at the levels that were set.
    np.testing.assert_array_equal(info["final_info"]["curriculum_level"], [0, 0, 0, 0])
    np.testing.assert_array_equal(env.levels, [0, 1, 2, 3])
    on_table = (env.sim.qpos[:, env._task.distractor_qadr + 2] > 0).sum(axis=1)
    np.testing.assert_array_equal(on_table, [0, 0, 0, 5])
    with pytest.raises(ValueError, match="curriculum level"):
        env.set_curriculum_level(9)


def test_single_env_is_num_envs_one():
    env = make_vec(1)
    obs, _ = env.reset(seed=5)
    single = make_single()
    sobs, _ = single.reset(seed=5)
    np.testing.assert_array_equal(obs["environment_state"][0], sobs["environment_state"])
    obs, r, term, trunc, info = env.step(obs["agent_pos"][:, -8:])
    assert r.shape == (1,) and term.shape == (1,)


@pytest.mark.parametrize(
    "bad, message",
    [
        (np.zeros((3, 8)), "shape"),
        (np.zeros((4, 7)), "shape"),
        (np.where(np.eye(4, 8) > 0, np.nan, 0.0), r"NaN or inf for env\(s\) \[0, 1, 2, 3\]"),
    ],
)
def test_bad_batched_actions(bad, message):
    env = make_vec(4)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(bad)


def test_step_before_reset_and_after_close():
    env = make_vec(2)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((2, 8)))
    env.reset(seed=0)
    env.close()
    env.close()  # idempotent
    with pytest.raises(RuntimeError, match="closed"):
        env.sim.step()


@pytest.mark.parametrize("single", [False, True], ids=["vector", "single"])
def test_step_reset_render_after_close_say_closed(single):
    env = make_single() if single else make_vec(2)
    env.reset(seed=0)
    env.close()
    action = np.zeros(env.action_space.shape)
    for method, call in [("step", lambda: env.step(action)), ("reset", lambda: env.reset(seed=1)),
                         ("render", env.render)]:
        with pytest.raises(RuntimeError, match=rf"^{method}\(\) after close\(\): the environment is closed; "
                                               "create a new one$"):
            call()


def test_thread_pool_shuts_down():
    import threading

    before = threading.active_count()
    for _ in range(5):
        env = make_vec(64, num_threads=2)
        env.reset(seed=0)
        env.step(np.zeros((64, 8)))
        env.close()
        del env
    gc.collect()
    assert threading.active_count() <= before + 1


def test_batched_rendering_subset():
    env = make_vec(5, obs_type="pixels_state", image_size=(48, 48))
    obs, _ = env.reset(seed=0)
    assert obs["pixels"]["front"].shape == (5, 48, 48, 3)
    imgs = env.render_cameras(env_ids=[1, 3], cameras=("wrist",), size=(32, 40))
    assert imgs["wrist"].shape == (2, 32, 40, 3)
    # Different cube positions give different images.
    assert not np.array_equal(obs["pixels"]["front"][0], obs["pixels"]["front"][1])
    frames = env.call("render")
    assert len(frames) == 5 and frames[0].shape == (480, 640, 3)
