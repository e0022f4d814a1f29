"""lerobot_grasp as a LeRobot 0.7 simulator: ``sim_settings`` and the batched ``vector_env_fns``.

LeRobot 0.7 builds every env from ``EnvConfig.sim_settings()``: an integration (a module of
``lerobot.sim.integrations``) plus its options.  A third-party package cannot add a module there,
so the env configs use the ``envhub`` integration with ``hub_path`` set to a folder of this
installed package (``lerobot_grasp/envs/lerobot_sim``): LeRobot loads its ``env.py`` (no download)
and forwards its ``vector_env_fns``, so ``lerobot-eval --eval.batch_size=50`` steps ONE batched
MuJoCo simulation of 50 envs, in one process.  ``--env.vectorization=gym`` takes LeRobot's
``gym`` integration instead (one ``gym.make`` env per batch entry, LeRobot's per-env path).

What LeRobot sees (``EnvDescriptor``):

* ``observation.state``: the robot's named state (:func:`lerobot_grasp.envs.names.state_names`);
* ``observation.environment_state``: the task's object state, named by the task (with
  ``state_layout=joined``, the sim robot's default, appended to ``observation.state`` instead);
* ``observation.images.front`` / ``.wrist`` with ``obs_type=pixels_state`` or ``pixels`` (the
  latter without ``observation.environment_state``: cameras + proprioception only).  With
  ``obs_type=state`` a front-camera *preview* ``observation.images.front`` is rendered for the
  first ``preview_envs`` envs only (black for the others; no policy of ours reads it): LeRobot
  0.7's ``lerobot-eval`` writes its videos from an RGB observation and fails without one;
* ``action``: named per action mode; ``control_mode`` ``position`` (``joint_pos``) or
  ``delta`` (velocity and Cartesian-delta modes);
* ``info["is_success"]`` per env, ``info["metrics"]`` (grasped / lifted / stacked flags).
"""

from __future__ import annotations

from functools import partial
from pathlib import Path
from typing import Any

#: The folder LeRobot's EnvHub integration loads ``env.py`` from.
SIM_DIR = str(Path(__file__).with_name("lerobot_sim"))
CONTROL_MODES = {
    "joint_pos": "position",
    "joint_vel": "delta",
    "ee_delta": "delta",
    "ee_delta_pos": "delta",
    "ee_delta_pos_yaw": "delta",
}


def semantics(action_mode: str) -> str:
    """Name of the observation/action conventions (what an action component means)."""
    return f"lerobot-grasp-{action_mode.replace('_', '-')}-v1"


def _task_of(gym_id: str):
    from lerobot_grasp.envs.registration import TASKS

    if gym_id not in TASKS:
        raise ValueError(f"unknown lerobot_grasp task {gym_id!r}; known: {sorted(TASKS)}")
    return TASKS[gym_id][0]


def settings(
    gym_id: str,
    fps: float,
    action_mode: str,
    obs_type: str,
    image_size: tuple[int, int],
    preview_size: tuple[int, int] | None,
    state_layout: str = "split",
) -> dict[str, Any]:
    """The settings LeRobot needs to describe an env without building it (names, features)."""
    from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGES, OBS_STATE

    from lerobot_grasp.envs.names import ROBOT_TYPE, action_names, state_names
    from lerobot_grasp.envs.vector_env import CAMERAS

    task_cls = _task_of(gym_id)
    states, actions = state_names(action_mode), action_names(action_mode)
    if obs_type == "pixels":  # proprioception only: nothing to join
        features: dict[str, tuple[int, ...]] = {OBS_STATE: (len(states),), ACTION: (len(actions),)}
    elif state_layout == "joined":  # one state vector, as a LeRobot Robot has
        states = states + list(task_cls.env_state_names)
        features = {OBS_STATE: (len(states),), ACTION: (len(actions),)}
    else:
        features = {OBS_STATE: (len(states),), OBS_ENV_STATE: (task_cls.env_state_dim,), ACTION: (len(actions),)}
    if obs_type in ("pixels_state", "pixels"):
        for cam in CAMERAS:
            features[f"{OBS_IMAGES}.{cam}"] = (*image_size, 3)
    elif preview_size:
        features[f"{OBS_IMAGES}.front"] = (*preview_size, 3)
    return {
        "fps": int(fps) if float(fps).is_integer() else float(fps),  # video writers need an integer rate
        "control_mode": CONTROL_MODES[action_mode],
        "semantics": semantics(action_mode),
        "state_names": states,
        "action_names": actions,
        "robot_type": ROBOT_TYPE,
        "features": features,
    }


def _vector_env(gym_id: str, num_envs: int, kwargs: dict[str, Any]):
    from lerobot_grasp.envs.registration import make_vector_env

    return make_vector_env(gym_id, num_envs=num_envs, autoreset=False, lerobot_metrics=True, **kwargs)


# ---------------------------------------------------------------- the EnvHub module interface
def vector_env_fns(task: str, n_envs: int, gym_id: str, **kwargs: Any):
    """``{suite: {0: factory}}``; the factory builds one non-autoresetting batch of ``n_envs``."""
    return {task: {0: partial(_vector_env, gym_id, n_envs, kwargs)}}


def make_env(n_envs: int = 1, use_async_envs: bool = False, gym_id: str = "lerobot_grasp/GraspCube-v0", **kwargs):
    """EnvHub's per-env fallback (LeRobot uses :func:`vector_env_fns` when it exists)."""
    import gymnasium as gym

    kwargs = {k: v for k, v in kwargs.items() if k not in ("num_threads", "preview_envs")}
    cls = gym.vector.AsyncVectorEnv if use_async_envs else gym.vector.SyncVectorEnv
    return cls([partial(gym.make, gym_id, **kwargs) for _ in range(n_envs)])


def sim_settings(task: str, gym_id: str = "lerobot_grasp/GraspCube-v0", **kwargs: Any) -> dict[str, Any]:
    """The suite's settings from its options (the env configs pass the same ones themselves)."""
    from lerobot_grasp.envs.registration import TASKS

    _task_of(gym_id)  # a clear error for an unknown task
    return settings(
        gym_id,
        kwargs.get("control_freq", TASKS[gym_id][1]().control_freq),  # this task's default rate
        kwargs.get("action_mode", "joint_pos"),
        kwargs.get("obs_type", "state"),
        tuple(kwargs.get("image_size", (128, 128))),
        tuple(kwargs["preview_size"]) if kwargs.get("preview_envs", 1) and kwargs.get("preview_size") else None,
        "joined" if kwargs.get("joined_state") else "split",
    )
