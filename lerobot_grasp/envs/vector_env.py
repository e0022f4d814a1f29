"""The batched environment: a ``gymnasium.vector.VectorEnv`` over N MuJoCo simulations.

One implementation for every task and every N: the single env (:mod:`lerobot_grasp.envs.env`) is
this class with ``num_envs=1`` and autoreset off.  Physics runs in MuJoCo's C thread pool; the
task computes observations, rewards and resets with numpy over the env axis; nothing in
:meth:`step` loops over envs in Python (rendering aside).

Autoreset is gymnasium's ``SAME_STEP`` mode, as LeRobot expects: an env that terminates or
truncates is reset inside the same ``step``; the returned observation is the first of the new
episode, and ``info["final_obs"]`` / ``info["final_info"]`` (masked by ``info["_final_obs"]`` /
``info["_final_info"]``) hold the last observation and info of the finished one.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv

from lerobot_grasp.envs import rng
from lerobot_grasp.envs.engine import BatchedSim, SimulationError
from lerobot_grasp.envs.robot import PandaController, robot_state_dim
from lerobot_grasp.envs.scene import build_model
from lerobot_grasp.envs.tasks.base import check_level
from lerobot_grasp.envs.visual import VISUAL_PRESETS, VisualRandomizer

CAMERAS = ("front", "wrist")
#: ``state``: robot state + the task's object state; ``pixels_state``: both, plus front + wrist
#: cameras; ``pixels``: cameras + the robot's proprioception only (what a real arm has: no object
#: state; :meth:`ManipulationVectorEnv.privileged_observation` still gives it to teachers/experts).
OBS_TYPES = ("state", "pixels_state", "pixels")
PIXEL_OBS_TYPES = ("pixels_state", "pixels")


class ManipulationVectorEnv(VectorEnv):
    """``num_envs`` copies of a task, stepped together."""

    metadata: dict[str, Any] = {
        "render_modes": ["rgb_array"],
        "autoreset_mode": AutoresetMode.SAME_STEP,
    }

    def __init__(
        self,
        task_cls,
        task_cfg,
        num_envs: int = 1,
        obs_type: str = "state",
        image_size: tuple[int, int] = (128, 128),
        render_mode: str | None = "rgb_array",
        render_size: tuple[int, int] = (480, 640),
        render_env_ids: list[int] | None = None,
        num_threads: int | None = None,
        autoreset: bool = True,
        preview_envs: int = 0,
        preview_size: tuple[int, int] | None = (96, 96),
        lerobot_metrics: bool = False,
        joined_state: bool = False,
        visual_randomization: str = "none",
    ) -> None:
        if obs_type not in OBS_TYPES:
            raise ValueError(f"obs_type must be one of {OBS_TYPES}, got {obs_type!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}")
        self._task = task_cls(task_cfg)
        self.cfg = task_cfg
        self.model = build_model(self._task.scene)
        self.frame_skip = task_cfg.frame_skip
        self.num_envs = int(num_envs)
        self.obs_type = obs_type
        self.image_size = tuple(image_size)
        self.render_mode = render_mode
        self.render_size = tuple(render_size)
        self.render_env_ids = list(render_env_ids) if render_env_ids is not None else list(range(min(self.num_envs, 10)))
        self.autoreset = autoreset
        #: ``obs_type=state``: a front-camera preview ``pixels["front"]`` for the first
        #: ``preview_envs`` envs (black for the rest), for videos of state-only rollouts.
        self.preview_envs = min(int(preview_envs), self.num_envs) if obs_type == "state" else 0
        self.preview_size = tuple(preview_size or (96, 96))
        #: Add ``info["metrics"]`` (per-env phase flags), which LeRobot 0.7 records per episode.
        self.lerobot_metrics = lerobot_metrics
        #: ``agent_pos`` carries the object state too (no ``environment_state``): a LeRobot Robot's layout.
        self.joined_state = joined_state
        self._metric_keys = dict(task_cls.eval_metrics) if lerobot_metrics else {}
        self._ever = {name: np.zeros(self.num_envs, dtype=bool) for name in self._metric_keys}
        self.metadata = dict(
            self.metadata,
            render_fps=int(round(task_cfg.control_freq)),
            autoreset_mode=AutoresetMode.SAME_STEP if autoreset else AutoresetMode.DISABLED,
        )
        self._max_episode_steps = task_cfg.max_episode_steps
        self.task_description = self._task.description
        #: Task name, as LeRobot envs expose it (``env.call("task")``).
        self.task = type(self._task).__name__.removesuffix("Task")

        self.sim = BatchedSim(self.model, self.num_envs, self.frame_skip, num_threads)
        self.controller = PandaController(
            self.sim,
            action_mode=task_cfg.action_mode,
            control_dt=1.0 / task_cfg.control_freq,
            joint_speed_scale=task_cfg.joint_speed_scale,
        )
        self._task.bind(self.sim, self.controller)
        if visual_randomization not in VISUAL_PRESETS:
            raise ValueError(f"visual_randomization must be one of {sorted(VISUAL_PRESETS)}, got {visual_randomization!r}")
        #: Lights, colours, cameras and pixel noise per env and episode (:mod:`lerobot_grasp.envs.visual`).
        self.visual = VisualRandomizer(self.sim, self.model, VISUAL_PRESETS[visual_randomization],
                                       [obj.name for obj in self._task.scene.objects])

        n = self.num_envs
        self.action_dim = self.controller.action_dim
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (self.action_dim,), dtype=np.float32)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, n)
        state_dim, env_dim = robot_state_dim(task_cfg.action_mode), self._task.env_state_dim
        if obs_type == "pixels":  # proprioception only (joined or split: there is no object state to join)
            spaces: dict[str, gym.Space] = {"agent_pos": gym.spaces.Box(-np.inf, np.inf, (state_dim,), dtype=np.float64)}
        elif joined_state:
            spaces = {"agent_pos": gym.spaces.Box(-np.inf, np.inf, (state_dim + env_dim,), dtype=np.float64)}
        else:
            spaces = {
                "agent_pos": gym.spaces.Box(-np.inf, np.inf, (state_dim,), dtype=np.float64),
                "environment_state": gym.spaces.Box(-np.inf, np.inf, (env_dim,), dtype=np.float64),
            }
        if obs_type in PIXEL_OBS_TYPES:
            h, w = self.image_size
            spaces["pixels"] = gym.spaces.Dict(
                {cam: gym.spaces.Box(0, 255, (h, w, 3), dtype=np.uint8) for cam in CAMERAS}
            )
        elif self.preview_envs:
            spaces["pixels"] = gym.spaces.Dict(
                {"front": gym.spaces.Box(0, 255, (*self.preview_size, 3), dtype=np.uint8)}
            )
        self.single_observation_space = gym.spaces.Dict(spaces)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, n)

        # Unseeded envs draw fresh entropy, as gymnasium envs do.
        self.keys = rng.seed_to_key(np.random.SeedSequence().generate_state(1, np.uint64)[0] + np.arange(n, dtype=np.uint64))
        self.episodes = np.zeros(n, dtype=np.int64)
        self.elapsed = np.zeros(n, dtype=np.int64)
        self.default_level = int(task_cfg.curriculum_level)
        self.levels = np.full(n, self.default_level, dtype=np.int64)
        #: Level each env takes at its next reset (set by a curriculum, e.g. the trainer's).
        self.next_levels = self.levels.copy()
        self._needs_reset = True
        self._np_random_seed = None

    # ------------------------------------------------------------------ what LeRobot reads
    def call(self, name: str, *args, **kwargs) -> tuple:
        """gymnasium ``VectorEnv.call``: an attribute or method result per env.

        ``render`` returns the frames of ``render_env_ids`` only (rendering every env of a large
        batch for a video would dominate the step time).
        """
        if name == "render":
            return tuple(self.render())
        attr = getattr(self, name)
        value = attr(*args, **kwargs) if callable(attr) else attr
        return tuple(value for _ in range(self.num_envs))

    def get_attr(self, name: str) -> tuple:
        return self.call(name)

    # ------------------------------------------------------------------ curriculum
    def set_curriculum_level(self, level, env_ids=None) -> None:
        """Set the level that envs take at their next reset (all envs, or ``env_ids``)."""
        check_level(level, len(self.cfg.levels))
        sel = slice(None) if env_ids is None else np.asarray(env_ids)
        self.next_levels[sel] = level

    # ------------------------------------------------------------------ exact save / restore
    def state_dict(self) -> dict[str, np.ndarray]:
        """Everything that determines the future of every env (for exactly resumable training)."""
        out = {"sim.state": self.sim.batch.state.copy()}
        for name, values in self.sim._expanded_fields().items():
            out[f"model.{name}"] = values.copy()
        for owner, obj, names in self._stateful():
            for name in names:
                out[f"{owner}.{name}"] = np.array(getattr(obj, name), copy=True)
        return out

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        if state["sim.state"].shape != self.sim.batch.state.shape:
            raise ValueError(
                f"saved env state has shape {state['sim.state'].shape}, this env {self.sim.batch.state.shape} "
                "(different num_envs or task)"
            )
        self.sim.batch.state[...] = state["sim.state"]
        for key, values in state.items():
            if key.startswith("model."):
                self.sim.expand(key[len("model."):])[...] = values
        for owner, obj, names in self._stateful():
            for name in names:
                getattr(obj, name)[...] = state[f"{owner}.{name}"]
        if self._task.randomize:
            self.sim.set_const()  # constants derived from the randomised masses
        self.sim.forward()
        self._needs_reset = False

    def _stateful(self) -> list[tuple[str, Any, tuple[str, ...]]]:
        """``(key prefix, owner, attribute names)`` of the arrays :meth:`state_dict` saves; the task
        lists its own in ``stateful``."""
        return [
            ("env", self, ("keys", "episodes", "elapsed", "levels", "next_levels")),
            ("controller", self.controller, ("arm_target", "arm_vel", "gripper_target", "yaw_target", "last_action")),
            ("task", self._task, tuple(self._task.stateful)),
        ]

    def observe(self) -> dict:
        """The current observation (as the last ``step``/``reset`` returned it)."""
        self._check_open("observe")
        return self._observe()

    # ------------------------------------------------------------------ reset
    def _check_open(self, method: str) -> None:
        if getattr(self, "closed", False):
            raise RuntimeError(f"{method}() after close(): the environment is closed; create a new one")

    def reset(self, *, seed=None, options: dict | None = None):
        self._check_open("reset")
        options = dict(options or {})
        n = self.num_envs
        if seed is not None and not np.isscalar(seed) and any(s is None for s in seed):
            # Per-env seeds with gaps (LeRobot's SimRobot resets with [None]): reseed only the given
            # envs; the others keep their key and move on to their next episode.
            if len(seed) != n:
                raise ValueError(f"seed must be an int or a list of {n} ints, got {seed!r}")
            given = [i for i, s in enumerate(seed) if s is not None]
            if given:
                self.keys[given] = rng.seed_to_key(np.asarray([seed[i] for i in given], dtype=np.int64))
                self.episodes[given] = 0
            seed = None
        if seed is not None:
            seeds = np.asarray([seed] if np.isscalar(seed) else seed, dtype=np.int64)
            if seeds.size == 1 and n > 1:
                seeds = seeds[0] + np.arange(n)
            if seeds.shape != (n,):
                raise ValueError(f"seed must be an int or a list of {n} ints, got {seed!r}")
            self.keys = rng.seed_to_key(seeds)
            self.episodes[:] = 0
        level = options.get("curriculum_level")
        if level is not None:
            level = np.broadcast_to(np.asarray(level), (n,)).copy()
            check_level(level, len(self.cfg.levels))
            self.next_levels[:] = level
        ids = np.arange(n)
        self._reset_ids(ids)
        self._needs_reset = False
        obs = self._observe()
        info = {"curriculum_level": self.levels.copy()}
        return obs, info

    def _reset_ids(self, ids: np.ndarray) -> None:
        self.levels[ids] = self.next_levels[ids]
        self.sim.reset(ids)
        self._task.reset(ids, self.keys[ids], self.episodes[ids], self.levels[ids])
        self.visual.reset(ids, self.keys[ids], self.episodes[ids])
        self.sim.forward(ids)
        self.episodes[ids] += 1
        self.elapsed[ids] = 0
        for ever in self._ever.values():
            ever[ids] = False

    # ------------------------------------------------------------------ step
    def _validate_action(self, actions) -> np.ndarray:
        a = np.asarray(actions, dtype=np.float64)
        expected = (self.num_envs, self.action_dim)
        if a.shape != expected:
            if a.shape == (self.action_dim,) and self.num_envs == 1:
                a = a[None]
            else:
                raise ValueError(
                    f"action has shape {a.shape}, expected {expected} (num_envs x action_dim for "
                    f"action_mode={self.cfg.action_mode!r})"
                )
        if not np.all(np.isfinite(a)):
            bad = np.unique(np.argwhere(~np.isfinite(a))[:, 0])
            raise ValueError(f"action contains NaN or inf for env(s) {bad.tolist()[:10]}; refusing to step")
        return np.clip(a, -1.0, 1.0)

    def step(self, actions):
        self._check_open("step")
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        a = self._validate_action(actions)
        self.controller.apply(a)
        try:
            self.sim.step()
        except SimulationError as exc:  # physics diverged in some envs: report, keep the rest
            raise RuntimeError(
                f"MuJoCo simulation failed in env(s) {exc.ids.tolist()[:10]}: {exc}. "
                "Reset the environment."
            ) from exc
        self.elapsed += 1
        reward, info = self._task.evaluate()
        terminated = self._task.terminated()
        truncated = (self.elapsed >= self._max_episode_steps) & ~terminated
        obs = self._observe()
        info["curriculum_level"] = self.levels.copy()
        if self._ever:  # LeRobot 0.7 keeps each metric's last value of an episode: report "ever"
            for name, key in self._metric_keys.items():
                self._ever[name] |= info[key].astype(bool)
            info["metrics"] = {name: ever.astype(np.float32) for name, ever in self._ever.items()}
        done = terminated | truncated
        if self.autoreset and done.any():
            ids = np.flatnonzero(done)
            info["final_obs"] = _copy_obs(obs)
            info["_final_obs"] = done.copy()
            info["final_info"] = {**{k: v.copy() for k, v in info.items()}, **{f"_{k}": done.copy() for k in info}}
            info["_final_info"] = done.copy()
            self._reset_ids(ids)
            obs = self._observe()
        elif done.any():
            self._needs_reset = bool(done.all()) if self.num_envs > 1 else True
        return obs, reward, terminated, truncated, info

    # ------------------------------------------------------------------ observation
    def _observe(self) -> dict:
        if self.obs_type == "pixels":
            obs: dict[str, Any] = {"agent_pos": self.controller.observe()}
        elif self.joined_state:
            obs = {"agent_pos": np.concatenate([self.controller.observe(), self._task.observe()], axis=1)}
        else:
            obs = {"agent_pos": self.controller.observe(), "environment_state": self._task.observe()}
        if self.obs_type in PIXEL_OBS_TYPES:
            obs["pixels"] = self.render_cameras()
            if self.visual.active:  # the episode's image noise (deterministic per env, episode and step)
                ids = np.arange(self.num_envs)
                obs["pixels"] = {cam: self.visual.add_noise(img, ids, self.keys, self.episodes, self.elapsed, c)
                                 for c, (cam, img) in enumerate(obs["pixels"].items())}
        elif self.preview_envs:
            frames = np.zeros((self.num_envs, *self.preview_size, 3), dtype=np.uint8)
            frames[: self.preview_envs] = self.sim.render(np.arange(self.preview_envs), "front", *self.preview_size, fast=True)
            obs["pixels"] = {"front": frames}
        return obs

    def privileged_observation(self) -> dict[str, np.ndarray]:
        """The state observation of every env (``agent_pos`` + ``environment_state``, split), whatever
        ``obs_type`` is: for teachers, scripted experts and critics, never for a camera policy."""
        self._check_open("privileged_observation")
        return {"agent_pos": self.controller.observe(), "environment_state": self._task.observe()}

    def render_cameras(self, env_ids=None, cameras=CAMERAS, size=None) -> dict[str, np.ndarray]:
        """Batched camera images ``{camera: (n, H, W, 3) uint8}`` for all envs or ``env_ids``."""
        self._check_open("render_cameras")
        ids = np.arange(self.num_envs) if env_ids is None else np.asarray(env_ids)
        h, w = size or self.image_size
        return self.sim.render_cameras(ids, tuple(cameras), h, w)

    def render(self):
        """Front-camera frames of ``render_env_ids`` at ``render_size`` (HWC uint8)."""
        self._check_open("render")
        if self.render_mode is None:
            return None
        h, w = self.render_size
        frames = self.sim.render(self.render_env_ids, "front", h, w)
        return list(frames)

    def close(self, **kwargs) -> None:
        if not getattr(self, "closed", False):
            self.sim.close()
        self.closed = True


def _copy_obs(obs: dict) -> dict:
    """A deep copy of a (nested) observation dict of arrays."""
    return {k: _copy_obs(v) if isinstance(v, dict) else v.copy() for k, v in obs.items()}
