"""Reach: put the TCP on a target point.  A complete third task, in one file, for tests/test_task_interface.py.

What a new task needs: a :class:`TaskConfig` subclass (its fields, a ``levels`` table), a
:class:`Task` subclass (scene, bind, reset, observe, evaluate), one registry line
(``register_task`` / ``TASKS``) and, for the LeRobot CLIs, a small ``ManipulationEnvConfig``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from lerobot.envs.configs import EnvConfig

from lerobot_grasp.envs import rng
from lerobot_grasp.envs.configs import ManipulationEnvConfig
from lerobot_grasp.envs.scene import FINGER_RANGE, HOME_QPOS, SceneSpec
from lerobot_grasp.envs.tasks.base import Task, TaskConfig

GYM_ID = "lerobot_grasp/Reach-v0"


@dataclass
class ReachLevel:
    target_range: float = 0.1  # target offset from the nominal point, uniform in [-r, r] per axis [m]


@dataclass
class ReachConfig(TaskConfig):
    episode_length_s: float = 2.0
    action_mode: str = "ee_delta_pos"
    target_nominal: tuple[float, float, float] = (0.5, 0.0, 0.3)
    success_dist: float = 0.02  # m
    levels: list[ReachLevel] = field(default_factory=lambda: [ReachLevel()])


class ReachTask(Task):
    description = "Move the hand to the target."
    env_state_dim = 6
    env_state_names = [f"target.{a}" for a in "xyz"] + [f"target_minus_tcp.{a}" for a in "xyz"]
    eval_metrics = {"success": "is_success", "near": "is_near"}
    stateful = ("target", "success")

    def __init__(self, cfg: ReachConfig) -> None:
        super().__init__(cfg)
        self.scene = SceneSpec(objects=[], timestep=cfg.physics_dt)
        self.target_range = np.array([lv.target_range for lv in cfg.levels])

    def bind(self, sim, controller) -> None:
        super().bind(sim, controller)
        self.target = np.tile(np.asarray(self.cfg.target_nominal, dtype=float), (sim.num_envs, 1))
        self.success = np.zeros(sim.num_envs, dtype=bool)

    def reset(self, ids, keys, episodes, levels) -> None:
        u = rng.uniform(keys, episodes, stream=2, num=3)
        self.target[ids] = np.asarray(self.cfg.target_nominal) + (2 * u - 1) * self.target_range[levels][:, None]
        self.ctl.reset(ids, np.tile(HOME_QPOS, (len(ids), 1)), np.full(len(ids), FINGER_RANGE[1]))
        self.success[ids] = False

    def observe(self) -> np.ndarray:
        return np.concatenate([self.target, self.target - self.ctl.tcp_pos()], axis=1)

    def evaluate(self):
        dist = np.linalg.norm(self.target - self.ctl.tcp_pos(), axis=1)
        near = dist < 2 * self.cfg.success_dist
        self.success |= dist < self.cfg.success_dist
        return -dist, {"is_success": self.success.copy(), "is_near": near, "tcp_to_target": dist}


@EnvConfig.register_subclass("lerobot_grasp_reach_test")
@dataclass
class ReachEnv(ManipulationEnvConfig):
    task: str | None = "Reach-v0"
    fps: int = int(ReachConfig().control_freq)
    episode_length: int = ReachConfig().max_episode_steps
    NUM_LEVELS = len(ReachConfig().levels)
    TASK_CLS = ReachTask
    DEFAULT_ACTION_MODE = "ee_delta_pos"


class ReachExpert:
    """A scripted runner (``reset`` / ``act(obs, task)``, as ``lerobot_grasp.eval`` drives one):
    a proportional step towards the target, gripper open."""

    def reset(self) -> None:
        pass

    def act(self, obs: dict, task: str) -> np.ndarray:
        to_target = obs["environment_state"][:, 3:6]
        step = np.clip(to_target / 0.02, -1.0, 1.0)  # PandaController.max_ee_step: 2 cm per step
        return np.concatenate([step, np.ones((len(step), 1))], axis=1)
