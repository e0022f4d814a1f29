"""Env observation / action spaces -> LeRobot dataset features (names, dtypes, shapes).

One recorded frame ``t`` holds the observation before step ``t`` and what step ``t`` gave:

=============================== ======================= ==========================================
feature                          from                     dtype / shape
=============================== ======================= ==========================================
``observation.state``            ``obs["agent_pos"]``     float32 ``(robot_state_dim,)``
``observation.environment_state`` ``obs["environment_state"]`` float32 ``(env_state_dim,)`` (not with ``obs_type=pixels``)
``observation.images.<cam>``     ``obs["pixels"][cam]``   video ``(H, W, 3)`` (``obs_type=pixels_state`` / ``pixels``)
``action``                       the action sent           float32 ``(action_dim,)`` (clipped to [-1, 1])
``next.reward``                  step reward               float32 ``(1,)``
``next.done``                    terminated or truncated   bool ``(1,)``
``next.success``                 ``info["is_success"]``    bool ``(1,)``
``next.info``                    numeric per-env info      float32 ``(k,)``: reward terms, phase flags
``sim.qpos``                     MuJoCo ``qpos``           float32 ``(nq,)``: the replay's 3D scene
=============================== ======================= ==========================================

``sim.qpos`` and ``next.info`` are not policy inputs: LeRobot's training typing only takes
``observation.*`` and ``action*`` keys, so they never reach a policy trained on the dataset.
"""

from __future__ import annotations

import numpy as np
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGES, OBS_STATE

from lerobot_grasp.envs.names import action_names, robot_layout

REWARD, DONE, SUCCESS, INFO, QPOS = "next.reward", "next.done", "next.success", "next.info", "sim.qpos"
#: Per-env info entries that are bookkeeping, not signals worth plotting.
_INFO_SKIP = {"curriculum_level", "is_success"}


def info_names(info: dict) -> list[str]:
    """Numeric per-env info keys recorded in ``next.info`` (sorted: reward terms, flags, measures)."""
    return sorted(
        k for k, v in info.items()
        if not k.startswith("_") and k not in _INFO_SKIP and k not in ("final_obs", "final_info")
        and isinstance(v, np.ndarray) and v.ndim == 1 and (v.dtype.kind in "biuf")
    )


def vector_features(action_mode: str, env_layout) -> dict[str, dict]:
    """``observation.state``, ``observation.environment_state`` and ``action`` features, named and
    sized by the contract (:mod:`lerobot_grasp.envs.names`; ``env_layout``: the task's
    ``env_layout``).  The one definition for sim recordings and converted ROS 2 recordings."""
    state, act = robot_layout(action_mode), action_names(action_mode)
    return {
        OBS_STATE: {"dtype": "float32", "shape": (state.dim,), "names": list(state.names)},
        OBS_ENV_STATE: {"dtype": "float32", "shape": (env_layout.dim,), "names": list(env_layout.names)},
        ACTION: {"dtype": "float32", "shape": (len(act),), "names": act},
    }


def dataset_features(env, info_keys: list[str], use_videos: bool = True) -> dict[str, dict]:
    """LeRobot features of a recording of ``env`` (a ``ManipulationVectorEnv``)."""
    space = env.single_observation_space
    vec = vector_features(env.cfg.action_mode, type(env._task).env_layout)
    feats: dict[str, dict] = {OBS_STATE: vec[OBS_STATE]}
    if "environment_state" in space.spaces:  # not with obs_type=pixels: cameras + proprioception only
        feats[OBS_ENV_STATE] = vec[OBS_ENV_STATE]
    if "pixels" in space.spaces:
        for cam, sub in space["pixels"].spaces.items():
            feats[f"{OBS_IMAGES}.{cam}"] = {
                "dtype": "video" if use_videos else "image",
                "shape": sub.shape,
                "names": ["height", "width", "channels"],
            }
    feats[ACTION] = vec[ACTION]
    feats[REWARD] = {"dtype": "float32", "shape": (1,), "names": None}
    feats[DONE] = {"dtype": "bool", "shape": (1,), "names": None}
    feats[SUCCESS] = {"dtype": "bool", "shape": (1,), "names": None}
    if info_keys:
        feats[INFO] = {"dtype": "float32", "shape": (len(info_keys),), "names": list(info_keys)}
    feats[QPOS] = {"dtype": "float32", "shape": (env.model.nq,), "names": None}
    return feats


def check_frame(frame: dict, features: dict[str, dict]) -> None:
    """A clear error for a frame whose keys, shapes or dtypes do not match ``features``.

    Checked before anything is written (LeRobot's own check runs inside ``add_frame``, after the
    episode buffer has started to fill).
    """
    keys = set(frame) - {"task"}
    missing, extra = sorted(set(features) - keys), sorted(keys - set(features))
    if missing or extra:
        raise ValueError(f"frame does not match the dataset features: missing {missing}, unexpected {extra}")
    for key, ft in features.items():
        value = frame[key]
        if ft["dtype"] in ("video", "image"):
            if not isinstance(value, np.ndarray) or value.dtype != np.uint8 or value.shape != tuple(ft["shape"]):
                got = (getattr(value, "shape", None), getattr(value, "dtype", type(value).__name__))
                raise ValueError(
                    f"feature {key!r}: expected a uint8 image of shape {tuple(ft['shape'])} (H, W, 3), got "
                    f"shape {got[0]} dtype {got[1]}"
                )
            continue
        arr = np.asarray(value)
        if arr.shape != tuple(ft["shape"]):
            raise ValueError(f"feature {key!r}: expected shape {tuple(ft['shape'])}, got {arr.shape}")
        if arr.dtype != np.dtype(ft["dtype"]):
            raise ValueError(f"feature {key!r}: expected dtype {ft['dtype']}, got {arr.dtype}")
        if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
            raise ValueError(f"feature {key!r} contains NaN or inf")


def check_policy_matches_env(policy_cfg, env_features: dict) -> None:
    """The policy's input/output features must exist in the env with the same shapes.

    ``env_features``: ``lerobot.envs.utils.env_to_policy_features(env_cfg)``.
    """
    problems = []
    for key, ft in {**(policy_cfg.input_features or {}), **(policy_cfg.output_features or {})}.items():
        have = env_features.get(key)
        if have is None:
            problems.append(f"{key} {tuple(ft.shape)} (the env has no such feature)")
        elif tuple(have.shape) != tuple(ft.shape):
            problems.append(f"{key}: policy {tuple(ft.shape)} vs env {tuple(have.shape)}")
    if problems:
        avail = {k: tuple(v.shape) for k, v in env_features.items()}
        raise ValueError(
            f"policy {policy_cfg.type!r} does not match the env: {'; '.join(problems)}. The env offers {avail}; "
            "pick the --env options the policy was trained with (e.g. --env.action_mode, --env.obs_type, "
            "--env.image_size)"
        )
