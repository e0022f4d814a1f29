"""gymnasium registration and the factories behind each id."""

from __future__ import annotations

import dataclasses

import gymnasium as gym

from lerobot_grasp.envs.tasks.grasp_cube import GraspCubeConfig, GraspCubeTask
from lerobot_grasp.envs.tasks.stack_blocks import StackBlocksConfig, StackBlocksTask

#: gym id -> (task class, task config class)
TASKS = {
    "lerobot_grasp/GraspCube-v0": (GraspCubeTask, GraspCubeConfig),
    "lerobot_grasp/StackBlocks-v0": (StackBlocksTask, StackBlocksConfig),
}

_ENV_KWARGS = {"obs_type", "image_size", "render_mode", "render_size", "preview_size", "joined_state"}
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


def make_grasp_cube_env(**kwargs):
    return make_env("lerobot_grasp/GraspCube-v0", **kwargs)


def make_grasp_cube_vector_env(num_envs: int = 1, **kwargs):
    return make_vector_env("lerobot_grasp/GraspCube-v0", num_envs=num_envs, **kwargs)


def make_stack_blocks_env(**kwargs):
    return make_env("lerobot_grasp/StackBlocks-v0", **kwargs)


def make_stack_blocks_vector_env(num_envs: int = 1, **kwargs):
    return make_vector_env("lerobot_grasp/StackBlocks-v0", num_envs=num_envs, **kwargs)


def register_gym_envs() -> None:
    if "lerobot_grasp/GraspCube-v0" not in gym.registry:
        gym.register(
            "lerobot_grasp/GraspCube-v0",
            entry_point="lerobot_grasp.envs.registration:make_grasp_cube_env",
            vector_entry_point="lerobot_grasp.envs.registration:make_grasp_cube_vector_env",
            max_episode_steps=GraspCubeConfig().max_episode_steps,
            disable_env_checker=True,
        )
    if "lerobot_grasp/StackBlocks-v0" not in gym.registry:
        gym.register(
            "lerobot_grasp/StackBlocks-v0",
            entry_point="lerobot_grasp.envs.registration:make_stack_blocks_env",
            vector_entry_point="lerobot_grasp.envs.registration:make_stack_blocks_vector_env",
            max_episode_steps=StackBlocksConfig().max_episode_steps,
            disable_env_checker=True,
        )
