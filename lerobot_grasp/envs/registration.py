"""The task registry: gymnasium ids and the factories behind them.

Adding a task is one task file (``envs/tasks/``) and one line in :data:`TASKS` (or, outside this
package, one :func:`register_task` call); the LeRobot ``--env.type`` of a task is a small
``ManipulationEnvConfig`` subclass (``envs/configs.py``).
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym

from lerobot_grasp.envs.tasks.grasp_cube import GraspCubeConfig, GraspCubeTask
from lerobot_grasp.envs.tasks.stack_blocks import StackBlocksConfig, StackBlocksTask

#: gym id -> (task class, task config class): one line per task.
TASKS = {
    "lerobot_grasp/GraspCube-v0": (GraspCubeTask, GraspCubeConfig),
    "lerobot_grasp/StackBlocks-v0": (StackBlocksTask, StackBlocksConfig),
}

_ENV_KWARGS = {"obs_type", "image_size", "render_mode", "render_size", "preview_size", "joined_state",
               "visual_randomization"}
_VEC_KWARGS = _ENV_KWARGS | {"render_env_ids", "num_threads", "autoreset", "preview_envs", "lerobot_metrics"}


def _split_kwargs(task_cfg_cls, kwargs: dict, allowed: set[str]):
    cfg_fields = {f.name for f in dataclasses.fields(task_cfg_cls)}
    unknown = set(kwargs) - cfg_fields - allowed
    if unknown:
        raise TypeError(
            f"unknown argument(s) {sorted(unknown)}; valid: task config fields {sorted(cfg_fields)} "
            f"and env options {sorted(allowed)}"
        )
    env_kwargs = {k: v for k, v in kwargs.items() if k in allowed}
    cfg = kwargs.get("task_cfg") or task_cfg_cls(**{k: v for k, v in kwargs.items() if k in cfg_fields})
    return cfg, env_kwargs


def make_env(gym_id: str, **kwargs):
    from lerobot_grasp.envs.env import ManipulationEnv

    task_cls, cfg_cls = TASKS[gym_id]
    cfg, env_kwargs = _split_kwargs(cfg_cls, kwargs, _ENV_KWARGS)
    return ManipulationEnv(task_cls, cfg, **env_kwargs)


def make_vector_env(gym_id: str, num_envs: int = 1, **kwargs):
    from lerobot_grasp.envs.vector_env import ManipulationVectorEnv

    task_cls, cfg_cls = TASKS[gym_id]
    kwargs.pop("max_episode_steps", None)  # the task config owns the episode length
    cfg, env_kwargs = _split_kwargs(cfg_cls, kwargs, _VEC_KWARGS)
    return ManipulationVectorEnv(task_cls, cfg, num_envs=num_envs, **env_kwargs)


def register_task(gym_id: str, task_cls, task_cfg_cls) -> None:
    """Add a task to :data:`TASKS` and register its gym id (``gym.make`` / ``gym.make_vec``)."""
    TASKS[gym_id] = (task_cls, task_cfg_cls)
    if gym_id not in gym.registry:
        gym.register(
            gym_id,
            entry_point="lerobot_grasp.envs.registration:make_env",
            vector_entry_point="lerobot_grasp.envs.registration:make_vector_env",
            kwargs={"gym_id": gym_id},
            max_episode_steps=task_cfg_cls().max_episode_steps,
            disable_env_checker=True,
        )


def register_gym_envs() -> None:
    for gym_id, (task_cls, task_cfg_cls) in list(TASKS.items()):
        register_task(gym_id, task_cls, task_cfg_cls)
