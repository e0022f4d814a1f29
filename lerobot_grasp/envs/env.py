"""The single environment: the batched env with ``num_envs=1`` (not a second implementation)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from lerobot_grasp.envs.vector_env import ManipulationVectorEnv


def _unbatch(x):
    if isinstance(x, dict):
        return {k: _unbatch(v) for k, v in x.items()}
    return x[0]


class ManipulationEnv(gym.Env):
    """A gymnasium ``Env`` over one simulation of a task."""

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"]}

    def __init__(self, task_cls, task_cfg, *, obs_type: str = "state", image_size=(128, 128),
                 render_mode: str | None = "rgb_array", render_size=(480, 640), preview_size=None,
                 joined_state: bool = False, visual_randomization: str = "none") -> None:
        # preview_size (obs_type=state): a front-camera frame in obs["pixels"]["front"] (LeRobot's videos).
        self.vec = ManipulationVectorEnv(
            task_cls, task_cfg, num_envs=1, obs_type=obs_type, image_size=image_size,
            render_mode=render_mode, render_size=render_size, render_env_ids=[0],
            num_threads=1, autoreset=False,
            preview_envs=int(preview_size is not None), preview_size=preview_size or (96, 96),
            joined_state=joined_state, visual_randomization=visual_randomization,
        )
        self.cfg = task_cfg
        self.metadata = dict(self.metadata, render_fps=self.vec.metadata["render_fps"])
        self.render_mode = render_mode
        self.observation_space = self.vec.single_observation_space
        self.action_space = self.vec.single_action_space
        self.task = self.vec.task
        self.task_description = self.vec.task_description

    # gymnasium's MuJoCo envs expose these
    @property
    def model(self):
        return self.vec.model

    @property
    def frame_skip(self) -> int:
        return self.vec.frame_skip

    def set_curriculum_level(self, level: int) -> None:
        self.vec.set_curriculum_level(level)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, info = self.vec.reset(seed=None if seed is None else [int(seed)], options=options)
        return _unbatch(obs), _unbatch_info(info)

    def step(self, action):
        a = np.asarray(action)
        if a.shape != self.action_space.shape:
            raise ValueError(
                f"action has shape {a.shape}, expected {self.action_space.shape} "
                f"(action_mode={self.cfg.action_mode!r})"
            )
        obs, reward, terminated, truncated, info = self.vec.step(a[None])
        return _unbatch(obs), float(reward[0]), bool(terminated[0]), bool(truncated[0]), _unbatch_info(info)

    def render(self):
        if self.render_mode is None:
            return None
        return self.vec.render()[0]

    def close(self) -> None:
        self.vec.close()


def _unbatch_info(info: dict) -> dict:
    out = {}
    for k, v in info.items():
        v = np.asarray(v)[0]
        out[k] = v.item() if v.ndim == 0 else v
    return out
