"""StackBlocks-v0: success detection, levels, intermediate-stage resets, curriculum, expert, CLIs."""

import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import lerobot_grasp  # noqa: F401
from lerobot_grasp.envs.curriculum import CurriculumConfig, SuccessCurriculum
from lerobot_grasp.envs.env import ManipulationEnv
from lerobot_grasp.envs.scene import HOME_QPOS
from lerobot_grasp.envs.tasks.stack_blocks import (
    BLUE,
    GREEN,
    RED,
    StackBlocksConfig,
    StackBlocksTask,
    StackLevel,
    default_stack_levels,
)
from lerobot_grasp.envs.vector_env import ManipulationVectorEnv
from lerobot_grasp.policies.experts.stack_blocks_expert import StackBlocksExpert

STILL = np.array([0.0, 0.0, 0.0, 0.0, 1.0])  # ee_delta_pos_yaw: stay, gripper open


def make_vec(n, **cfg):
    return ManipulationVectorEnv(StackBlocksTask, StackBlocksConfig(**cfg), num_envs=n, render_mode=None,
                                 autoreset=False, num_threads=1)


def place(env, i, positions):
    """Put the blocks of env ``i`` at ``positions`` (3 x 3), upright, at rest."""
    t = env._task
    for b, p in enumerate(positions):
        env.sim.qpos[i, t.qadr[b] : t.qadr[b] + 7] = [*p, 1.0, 0.0, 0.0, 0.0]
        env.sim.qvel[i, t.dadr[b] : t.dadr[b] + 6] = 0.0
    t.base_xy[i] = positions[RED][:2]
    env.sim.forward()


def run(env, action, steps):
    infos = []
    for _ in range(steps):
        *_, info = env.step(np.broadcast_to(action, (env.num_envs, len(action))))
        infos.append(info)
    return infos


def test_gymnasium_env_checker_and_layout():
    env = gym.make("lerobot_grasp/StackBlocks-v0")
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert obs["environment_state"].shape == (StackBlocksTask.env_state_dim,) == (49,)
    assert obs["agent_pos"].shape == (26,)  # ee_delta_pos_yaw: 21 + 5
    assert env.action_space.shape == (5,)
    assert env.unwrapped.task == "StackBlocks"
    env.close()


def test_success_detection_tower_toppled_and_held():
    env = make_vec(3, curriculum_level=2)
    env.reset(seed=0)
    x, y = 0.5, 0.0
    tower = [(x, y, 0.025), (x, y, 0.075), (x, y, 0.125)]
    place(env, 0, tower)
    # Toppled: blue on the table next to the two-block tower.
    place(env, 1, [(x, y, 0.025), (x, y, 0.075), (x + 0.1, y, 0.025)])
    # Misaligned: blue overhangs green by 3.5 cm and falls off.
    place(env, 2, [(x, y, 0.025), (x, y, 0.075), (x + 0.035, y, 0.125)])
    infos = run(env, STILL, 75)  # 3 s
    final = infos[-1]
    assert final["is_success"].tolist() == [True, False, False]
    assert final["num_stacked"].tolist() == [3, 2, 2]
    assert env._task.block_pos()[2, BLUE, 2] < 0.1  # really fell
    # Success needs the tower still for success_hold_steps steps: not at the first step.
    assert not infos[0]["is_success"][0] and infos[-1]["is_stacked3"][0]
    np.testing.assert_allclose(env._task.block_pos()[0], tower, atol=1e-3)  # no creep over 3 s


def _held_on_tower_env():
    """Envs whose blue block sits on the tower, still squeezed by the gripper (stage 3 reset)."""
    levels = default_stack_levels()
    levels[2] = StackLevel(pos_range=0.0, rot_range=0.0, intermediate_fraction=1.0)
    env = make_vec(8, curriculum_level=2, intermediate_starts=True, levels=levels,
                   held_hover_range=(0.001, 0.001), held_xy_range=0.0)
    obs, _ = env.reset(seed=3)
    return env, obs


def test_block_still_held_is_not_stacked_until_released():
    env, obs = _held_on_tower_env()
    es = obs["environment_state"]
    held_blue = (es[:, 46] == 1) & (es[:, 48] == 1)  # active = blue and grasped
    assert held_blue.sum() >= 2
    closed = np.array([0.0, 0.0, 0.0, 0.0, -1.0])
    infos = run(env, closed, 20)
    assert not infos[-1]["is_success"][held_blue].any()
    assert (infos[-1]["num_stacked"][held_blue] == 2).all()  # blue touched by the pads
    assert infos[-1]["is_grasped"][held_blue].all()
    infos = run(env, STILL, 30)  # open the gripper: the tower stands alone
    assert infos[-1]["is_success"][held_blue].all()
    assert (infos[-1]["num_stacked"][held_blue] == 3).all()


def test_reset_stages_per_level():
    # Evaluation resets: every block on the table, the robot at home, gripper open.
    env = make_vec(6, curriculum_level=2)
    obs, _ = env.reset(seed=1)
    pos = env._task.block_pos()
    np.testing.assert_allclose(pos[:, :, 2], 0.025, atol=1e-6)
    np.testing.assert_allclose(obs["agent_pos"][:, :7], np.tile(HOME_QPOS, (6, 1)), atol=1e-9)
    gaps = np.linalg.norm(pos[:, :, None, :2] - pos[:, None, :, :2], axis=-1)[:, [0, 0, 1], [1, 2, 2]]
    assert gaps.min() > 0.072  # never overlapping
    # Training resets with intermediate stages: level 1 -> green held; level 2 -> all three kinds.
    levels = default_stack_levels()
    levels[1].intermediate_fraction = levels[2].intermediate_fraction = 1.0
    env = make_vec(24, curriculum_level=1, intermediate_starts=True, levels=levels)
    obs, _ = env.reset(seed=2)
    es = obs["environment_state"]
    assert (es[:, 45] == 1).all() and (es[:, 48] == 1).all()  # active green, grasped
    assert (env._task.block_pos()[:, GREEN, 2] > 0.075).all()
    obs, _ = env.reset(seed=2, options={"curriculum_level": 2})
    es, pos = obs["environment_state"], env._task.block_pos()
    green_held = (es[:, 45] == 1) & (es[:, 48] == 1)
    green_stacked = (es[:, 46] == 1) & (es[:, 48] == 0)
    blue_held = (es[:, 46] == 1) & (es[:, 48] == 1)
    assert green_held.any() and green_stacked.any() and blue_held.any()
    assert (green_held | green_stacked | blue_held).all()
    assert (pos[green_stacked | blue_held, GREEN, 2] > 0.07).all()
    # Held blocks stay held (the grasp formed during reset) when the gripper stays closed.
    infos = run(env, np.array([0.0, 0.0, 0.0, 0.0, -1.0]), 10)
    assert infos[-1]["is_grasped"][green_held | blue_held].all()


@pytest.mark.parametrize("level", [0, 1, 2])
def test_expert_solves_each_level(level):
    env = make_vec(4, curriculum_level=level)
    obs, _ = env.reset(seed=100 + level)
    expert = StackBlocksExpert()
    success = np.zeros(4, dtype=bool)
    for _ in range(env._max_episode_steps):
        obs, r, term, trunc, info = env.step(expert.act(obs["agent_pos"], obs["environment_state"]))
        new = info["is_success"] & ~success
        # The level's goal holds when success is declared: 0 green lifted, 1 two, 2 three stacked.
        if level == 0:
            assert info["is_grasped"][new].all() and (info["active_block"][new] == GREEN).all()
        else:
            assert (info["num_stacked"][new] == level + 1).all() and info["is_released"][new].all()
        success |= info["is_success"]
        if success.all():
            break
    assert success.all(), f"level {level}: expert succeeded in {success.sum()}/4"


def test_staged_reward_orders_the_stages():
    env = make_vec(3, curriculum_level=2)
    env.reset(seed=0)
    x, y = 0.5, 0.0
    place(env, 0, [(x, y, 0.025), (x, -0.16, 0.025), (x, 0.16, 0.025)])  # nothing stacked
    place(env, 1, [(x, y, 0.025), (x, y, 0.075), (x, 0.16, 0.025)])  # two
    place(env, 2, [(x, y, 0.025), (x, y, 0.075), (x, y, 0.125)])  # three
    infos = run(env, STILL, 12)
    r = sum(infos[-1][k] for k in infos[-1] if k.startswith("reward_"))
    assert r[0] < r[1] < r[2]
    assert infos[-1]["reward_stack"].tolist() == [0.0, 10.0, 20.0]
    assert infos[-1]["reward_done"][2] > 0 and infos[-1]["reward_done"][:2].tolist() == [0.0, 0.0]


def test_batched_equals_single_env(rng):
    actions = rng.uniform(-1, 1, size=(25, 3, 5))
    cfg = dict(curriculum_level=2, intermediate_starts=True)
    vec = make_vec(3, **cfg)
    obs, _ = vec.reset(seed=[40, 41, 42])
    traj_vec = [obs["environment_state"].copy()]
    for a in actions:
        obs, *_ = vec.step(a)
        traj_vec.append(obs["environment_state"].copy())
    for i in range(3):
        single = ManipulationEnv(StackBlocksTask, StackBlocksConfig(**cfg))
        sobs, _ = single.reset(seed=40 + i)
        np.testing.assert_array_equal(sobs["environment_state"], traj_vec[0][i])
        for t, a in enumerate(actions):
            sobs, *_ = single.step(a[i])
            np.testing.assert_array_equal(sobs["environment_state"], traj_vec[t + 1][i])
        single.close()


def test_curriculum_promotes_on_stack_success():
    cur = SuccessCurriculum(CurriculumConfig(min_episodes=10, success_threshold=0.7, replay_fraction=0.25), 3)
    cur.record(np.zeros(10), np.r_[np.ones(6), np.zeros(4)])
    assert not cur.update() and cur.level == 0  # 60% < 70%
    cur.record(np.zeros(10), np.r_[np.ones(8), np.zeros(2)])
    assert cur.update() and cur.level == 1
    levels = cur.sample_levels(400, np.random.default_rng(0))
    assert set(levels) == {0, 1} and 0.15 < (levels == 0).mean() < 0.35
    # The env applies per-env levels at the next reset (success rule follows the level).
    env = make_vec(3)
    env.set_curriculum_level(np.array([0, 1, 2]))
    env.reset(seed=0)
    assert env._task.levels.tolist() == [0, 1, 2]
    with pytest.raises(ValueError, match="curriculum level"):
        env.set_curriculum_level(3)


def test_bad_config_is_a_clear_error():
    with pytest.raises(ValueError, match="too close"):
        StackBlocksTask(StackBlocksConfig(slots=((0.5, -0.06), (0.5, 0.0), (0.5, 0.06))))
    with pytest.raises(ValueError, match="exactly 3 curriculum levels"):
        StackBlocksTask(StackBlocksConfig(levels=default_stack_levels()[:2]))
    from lerobot_grasp.envs.configs import EnvConfigError, StackBlocksEnv

    with pytest.raises(EnvConfigError, match="randomization"):
        StackBlocksEnv(randomization="train")


def test_state_dict_round_trip():
    env = make_vec(2, curriculum_level=2, intermediate_starts=True)
    env.reset(seed=5)
    run(env, np.array([0.3, -0.2, 0.1, 0.2, -1.0]), 5)
    state = env.state_dict()
    assert "task.base_xy" in state
    after = [i["num_stacked"].copy() for i in run(env, STILL, 5)]
    obs_a = env.observe()["environment_state"]
    env.load_state_dict(state)
    again = [i["num_stacked"].copy() for i in run(env, STILL, 5)]
    np.testing.assert_array_equal(env.observe()["environment_state"], obs_a)
    assert all((a == b).all() for a, b in zip(after, again))


def test_lerobot_eval_cli_with_expert(tmp_path):
    out = tmp_path / "eval"
    bin_dir = Path(sys.executable).parent
    proc = subprocess.run(
        [str(bin_dir / "lerobot-eval"), "--env.type=stack_blocks", "--env.curriculum_level=2",
         "--policy.type=stack_expert", "--eval.n_episodes=2", "--eval.batch_size=2",
         "--env.render_height=96", "--env.render_width=128", f"--output_dir={out}"],
        capture_output=True, text=True, timeout=600, env=dict(os.environ, MUJOCO_GL="egl"),
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    info = json.loads((out / "eval_info.json").read_text())["overall"]
    assert info["n_episodes"] == 2 and info["pc_success"] == 100.0


TINY_STACK = [
    "--env.type=stack_blocks", "--env.intermediate_starts=true", "--num_envs=16", "--policy.num_steps_per_env=8",
    "--policy.num_mini_batches=2", "--policy.num_learning_epochs=2", "--policy.actor_hidden_dims=[32,32]",
    "--policy.critic_hidden_dims=[32,32]", "--eval_freq=0", "--progress_bar=false", "--expert=stack_expert",
    "--bc_coef=1.0", "--policy.schedule=fixed",
]


def _cli(name, *args):
    bin_dir = Path(sys.executable).parent
    env = dict(os.environ, MUJOCO_GL="egl", OMP_NUM_THREADS="1")
    return subprocess.run([str(bin_dir / name), *args], capture_output=True, text=True, timeout=600, env=env)


def test_ppo_with_expert_bc_resumes_exactly_and_evaluates(tmp_path):
    from safetensors.torch import load_file

    straight, resumed = tmp_path / "straight", tmp_path / "resumed"
    p = _cli("lerobot-grasp-train", *TINY_STACK, "--max_iterations=4", "--save_freq=2", f"--output_dir={straight}")
    assert p.returncode == 0, p.stderr[-3000:]
    assert _cli("lerobot-grasp-train", *TINY_STACK, "--max_iterations=2", "--save_freq=2",
                f"--output_dir={resumed}").returncode == 0
    p = _cli("lerobot-grasp-train", f"--output_dir={resumed}", "--resume=true", "--max_iterations=4")
    assert p.returncode == 0, p.stderr[-3000:]
    a = load_file(straight / "checkpoints" / "last" / "pretrained_model" / "model.safetensors")
    b = load_file(resumed / "checkpoints" / "last" / "pretrained_model" / "model.safetensors")
    assert all(np.array_equal(a[k].numpy(), b[k].numpy()) for k in a)
    state = json.loads((straight / "checkpoints" / "last" / "training_state" / "trainer_state.json").read_text())
    bc = [h["bc_loss"] for h in state["history"]]
    assert len(bc) == 4 and all(np.isfinite(bc)) and bc[-1] < bc[0]  # the policy moves towards the expert
    # The trained policy goes through lerobot-grasp-eval's per-level stacking report.
    out = tmp_path / "eval"
    p = _cli("lerobot-grasp-eval", f"--policy.path={straight / 'checkpoints' / 'last' / 'pretrained_model'}",
             "--env.type=stack_blocks", "--env.episode_length=50", "--n_episodes=2", "--suite=levels",
             f"--output_dir={out}")
    assert p.returncode == 0, p.stderr[-3000:]
    rows = json.loads((out / "eval_info.json").read_text())["suites"]["levels"]
    assert [r["condition"] for r in rows] == ["level0", "level1", "level2"]
    assert {"success_rate", "grasp_rate", "stack2_rate", "stack3_rate"} <= set(rows[0])
    # An expert that cannot label arbitrary states is refused with a clear message.
    from lerobot_grasp.rl.runner import make_expert

    with pytest.raises(ValueError, match="stateless scripted experts"):
        make_expert("grasp_expert")


@pytest.mark.parametrize("name", ["stack_blocks_ppo.yaml", "stack_blocks_ppo_cpu.yaml"])
def test_shipped_training_configs_parse(name, monkeypatch):
    import draccus

    from lerobot_grasp.scripts.train import TrainPPOConfig

    path = Path(__file__).resolve().parents[1] / "configs" / name
    monkeypatch.setattr(sys, "argv", ["lerobot-grasp-train", f"--config_path={path}"])
    cfg = draccus.parse(config_class=TrainPPOConfig, config_path=str(path), args=[])
    cfg.validate()
    assert cfg.env.type == "stack_blocks" and cfg.env.intermediate_starts and cfg.expert == "stack_expert"
    assert cfg.bc_coef > 0 and cfg.policy.schedule == "fixed"
    cfg.eval_episodes = 2
    env = cfg.env.make_batched(2, evaluation=True, num_threads=cfg.num_threads)
    assert env.unwrapped.cfg.intermediate_starts is False  # the trainer evaluates from scratch
    env.close()


def test_shipped_stack_policy_still_stacks():
    """policies/stack_blocks_ppo keeps working with the current env (a physics/obs regression guard)."""
    import lerobot_grasp.plugin  # noqa: F401
    from lerobot_grasp.envs.configs import StackBlocksEnv
    from lerobot_grasp.eval.evaluate import Condition, LeRobotPolicyRunner, run_condition

    env_cfg = StackBlocksEnv()
    path = Path(__file__).resolve().parents[1] / "policies" / "stack_blocks_ppo"
    runner = LeRobotPolicyRunner.from_pretrained(path, env_cfg, device="cpu")
    row = run_condition(runner, Condition("level2", 2, levels=None), 20, env_cfg, seed=777)
    # 95% [89, 98] over 100 held-out episodes when shipped (and the seed-777 episodes here are
    # neither its selection nor its test seeds); >= 70% of 20 rules out a regressed policy.
    assert row["success_rate"] >= 0.7, row
