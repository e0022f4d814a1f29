"""What every task shares: the config fields and checks (:class:`TaskConfig`) and the interface the
batched env calls (:class:`Task`).

A task is one file in this folder (a ``TaskConfig`` subclass + a ``Task`` subclass) and one line
in :data:`lerobot_grasp.envs.registration.TASKS`; ``tests/tasks_reach.py`` is a complete example.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from lerobot_grasp.envs.engine import BatchedSim
from lerobot_grasp.envs.robot import ACTION_MODES, DEFAULT_JOINT_SPEED_SCALE, PandaController
from lerobot_grasp.envs.scene import PHYSICS_DT, SceneSpec

#: A pad's contact force counts as squeezing when within 45 degrees of the closing direction.
SQUEEZE_COS = 0.7


def check_level(level, num_levels: int) -> None:
    """Raise ValueError unless ``level`` (an int or an array of them) is in ``[0, num_levels)``."""
    arr = np.asarray(level)
    if arr.dtype.kind not in "iu" or np.any(arr < 0) or np.any(arr >= num_levels):
        raise ValueError(
            f"curriculum level must be an integer in [0, {num_levels - 1}], got {level!r}"
        )


def squeeze_forces(pad_forces: np.ndarray, y_hand: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Squeezing force of each finger pad, and the norm of its contact force.

    ``pad_forces``: ``(N, ..., 2, 3)`` contact forces (world frame) of the left and right pad on
    something (``...``: e.g. one entry per block); ``y_hand``: ``(N, 3)`` the hand's y axis (the
    fingers' closing direction).  A pad's force counts (projected on its closing direction) only
    when it lies within 45 degrees of that direction: pads pressing on the top of an object, or
    brushing its side, do not squeeze it.  Returns ``(squeeze, norm)``, both ``(N, ..., 2)``.
    """
    mid = "abcdefgh"[: pad_forces.ndim - 3]
    along = np.einsum(f"n{mid}pk,nk->n{mid}p", pad_forces, y_hand) * np.array([-1.0, 1.0])
    norm = np.sqrt(np.einsum(f"n{mid}pk,n{mid}pk->n{mid}p", pad_forces, pad_forces))
    # A squeeze is mostly along the closing axis (friction carrying the object's weight is small
    # next to it); a push on the top face is mostly vertical, however the pads slide.
    return np.where(along >= SQUEEZE_COS * norm, along, 0.0), norm


@dataclass
class TaskConfig:
    """Fields every task config has: control timing, action mode, curriculum level.

    A task's config subclasses this, adds its own fields (a ``levels`` list among them: the
    curriculum table, one entry per level) and may change these defaults by re-declaring them.
    """

    control_freq: float = 25.0  # Hz
    physics_dt: float = PHYSICS_DT  # s (4 physics steps per 25 Hz control step)
    episode_length_s: float = 5.0
    action_mode: str = "joint_pos"
    joint_speed_scale: float = DEFAULT_JOINT_SPEED_SCALE  # share of the published joint velocity limits
    curriculum_level: int = 0

    def validate(self) -> None:
        """Raise ValueError on an invalid field (a subclass extends this with its own fields)."""
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be one of {ACTION_MODES}, got {self.action_mode!r}")
        check_level(self.curriculum_level, len(self.levels))
        if self.control_freq <= 0 or self.physics_dt <= 0 or self.episode_length_s <= 0:
            raise ValueError("control_freq, physics_dt and episode_length_s must be positive")
        ratio = 1.0 / (self.control_freq * self.physics_dt)
        if abs(ratio - round(ratio)) > 1e-6:
            raise ValueError(
                f"1 / (control_freq * physics_dt) must be an integer (physics steps per control "
                f"step), got {ratio:.4f}"
            )

    @property
    def frame_skip(self) -> int:
        """Physics steps per control step."""
        return int(round(1.0 / (self.control_freq * self.physics_dt)))

    @property
    def max_episode_steps(self) -> int:
        return int(round(self.episode_length_s * self.control_freq))


class Task:
    """A task's reset distribution, object observation, reward and success, batch-first.

    :class:`~lerobot_grasp.envs.vector_env.ManipulationVectorEnv` builds the task from its config
    (``__init__`` sets ``scene``, the objects the MJCF gets), builds the model and the sim, calls
    :meth:`bind` once, then :meth:`reset` for the envs that start an episode and, after every
    control step, :meth:`evaluate` and :meth:`terminated`; :meth:`observe` gives the
    ``environment_state``.  Every array is ``(N, ...)`` over the envs.
    """

    #: The language instruction (LeRobot's ``task``).
    description: ClassVar[str] = ""
    #: Length of :meth:`observe`'s rows.
    env_state_dim: ClassVar[int] = 0
    #: Names of the ``environment_state`` components (datasets, LeRobot descriptor, ROS 2 adapter).
    env_state_names: ClassVar[list[str]] = []
    #: ``lerobot-grasp-eval`` / LeRobot ``info["metrics"]``: metric name -> info key of a flag
    #: (the rate is "happened in the episode"); ``success`` -> ``is_success`` is required.
    eval_metrics: ClassVar[dict[str, str]] = {"success": "is_success"}
    #: Task arrays (attributes, ``(N, ...)``) that ``ManipulationVectorEnv.state_dict`` saves for
    #: an exact resume: everything that carries over from one step to the next.
    stateful: ClassVar[tuple[str, ...]] = ()
    #: True when the task writes per-env model parameters (masses, sizes): restoring a saved state
    #: then recomputes the constants MuJoCo derives from them.
    randomize: bool = False

    scene: SceneSpec

    def __init__(self, cfg: TaskConfig) -> None:
        cfg.validate()
        self.cfg = cfg

    @classmethod
    def eval_shifts(cls) -> list[dict]:
        """``lerobot-grasp-eval``'s generalisation suite: ``Condition`` fields (name, level,
        task-config ``overrides``, description) per shift; none by default."""
        return []

    def bind(self, sim: BatchedSim, controller: PandaController) -> None:
        """Look up the task's model ids in ``sim`` and allocate its per-env arrays (a subclass
        extends this)."""
        self.sim, self.ctl = sim, controller

    def reset(self, ids: np.ndarray, keys: np.ndarray, episodes: np.ndarray, levels: np.ndarray) -> None:
        """Sample a new episode for envs ``ids`` (robot through the controller's ``reset``, objects),
        drawing from ``rng.uniform(keys, episodes, stream=...)`` at the curriculum ``levels``."""
        raise NotImplementedError

    def observe(self) -> np.ndarray:
        """``environment_state``: ``(N, env_state_dim)``."""
        raise NotImplementedError

    def evaluate(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """``(reward (N,), info)`` of the current state; ``info["is_success"]`` is required."""
        raise NotImplementedError

    def terminated(self) -> np.ndarray:
        """``(N,)`` bool: the episode cannot go on (an object fell off the table, ...)."""
        return np.zeros(self.sim.num_envs, dtype=bool)
