"""The task interface: a third task (tests/tasks_reach.py) is one file + one registry line, and every
tool (gym ids, the batched env, exact state save/restore, evaluation) takes it as it is."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from tasks_reach import GYM_ID, ReachConfig, ReachEnv, ReachExpert, ReachTask

from lerobot_grasp.envs.registration import TASKS, register_task
from lerobot_grasp.envs.tasks.base import SQUEEZE_COS, TaskConfig, check_level, squeeze_forces
from lerobot_grasp.envs.tasks.grasp_cube import GraspCubeConfig
from lerobot_grasp.envs.tasks.stack_blocks import StackBlocksConfig
from lerobot_grasp.eval.evaluate import generalization_conditions, level_conditions, run_condition

register_task(GYM_ID, ReachTask, ReachConfig)  # the one registry line


def test_registered_task_builds_steps_and_resets_through_gym():
    assert TASKS[GYM_ID] == (ReachTask, ReachConfig)
    env = gym.make(GYM_ID)
    obs, _ = env.reset(seed=1)
    assert obs["environment_state"].shape == (6,)
    obs, reward, term, trunc, info = env.step(np.zeros(4, dtype=np.float32))
    assert np.isfinite(reward) and not term and "is_success" in info
    env.close()
    vec = gym.make_vec(GYM_ID, num_envs=3, vectorization_mode="vector_entry_point", autoreset=False)
    obs, _ = vec.reset(seed=2)
    assert obs["agent_pos"].shape[0] == 3 and obs["environment_state"].shape == (3, 6)
    assert len({tuple(t) for t in obs["environment_state"][:, :3]}) == 3  # a target per env
    vec.close()


def test_state_dict_saves_the_task_declared_arrays():
    env = ReachEnv(obs_type="state").make_batched(2)
    env.reset(seed=3)
    state = env.state_dict()
    assert {"task.target", "task.success"} <= set(state) and not any("cube_half" in k for k in state)
    target = env._task.target.copy()
    env.reset(seed=4)
    env.load_state_dict(state)
    np.testing.assert_array_equal(env._task.target, target)
    env.close()


def test_evaluation_code_runs_the_new_task():
    env_cfg = ReachEnv(obs_type="state")
    assert env_cfg.action_mode == "ee_delta_pos" and env_cfg.fps == 25
    assert [c.level for c in level_conditions(env_cfg.NUM_LEVELS)] == [0]
    assert generalization_conditions(ReachTask) == []
    row = run_condition(ReachExpert(), level_conditions(env_cfg.NUM_LEVELS)[0], 4, env_cfg, seed=5, num_threads=1)
    assert row["metrics"] == ["success", "near"]
    assert row["success_rate"] == 1.0 and row["near_rate"] == 1.0, row


def test_task_config_base_checks_timing_level_and_action_mode():
    for cfg_cls in (GraspCubeConfig, StackBlocksConfig, ReachConfig):
        assert issubclass(cfg_cls, TaskConfig)
        assert cfg_cls().frame_skip == 4
        with pytest.raises(ValueError, match="must be an integer"):
            cfg_cls(physics_dt=0.003).validate()
        with pytest.raises(ValueError, match="curriculum level must be an integer"):
            cfg_cls(curriculum_level=len(cfg_cls().levels)).validate()
        with pytest.raises(ValueError, match="action_mode must be one of"):
            cfg_cls(action_mode="torque").validate()
    assert StackBlocksConfig().max_episode_steps == 375 and GraspCubeConfig().max_episode_steps == 125
    check_level(np.array([0, 3]), 4)
    with pytest.raises(ValueError):
        check_level(1.0, 4)
    assert {f.name for f in dataclasses.fields(TaskConfig)} <= {f.name for f in dataclasses.fields(ReachConfig)}


def test_squeeze_forces_counts_only_forces_along_the_closing_direction():
    y = np.array([[0.0, 1.0, 0.0]])
    # left pad pushes along -y, right along +y (squeezing); then a push on the top face (along -z).
    f = np.array([[[0.0, -3.0, 0.5], [0.0, 2.0, -0.1]]])
    squeeze, norm = squeeze_forces(f, y)
    np.testing.assert_allclose(squeeze, [[3.0, 2.0]])
    np.testing.assert_allclose(norm, np.linalg.norm(f, axis=-1))
    top = np.array([[[0.0, -1.0, -3.0], [0.0, 1.0, -3.0]]])
    assert np.all(squeeze_forces(top, y)[0] == 0.0) and 1.0 / np.hypot(1, 3) < SQUEEZE_COS
    per_block = np.stack([f[0], top[0]])[None]  # (N, 2 blocks, 2 pads, 3)
    sq, nm = squeeze_forces(per_block, y)
    assert sq.shape == nm.shape == (1, 2, 2)
    np.testing.assert_allclose(sq, [[[3.0, 2.0], [0.0, 0.0]]])
