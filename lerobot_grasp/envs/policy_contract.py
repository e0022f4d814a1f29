"""The env takes the action mode and observation type the policy of the command line declares.

``lerobot-eval --policy.path=P --env.type=grasp_cube`` must work with no further flag for every
policy we ship or train: PPO in ``ee_delta_pos_yaw``, ACT / Diffusion on camera demos.  A
LeRobot env config is parsed before the policy, so the env config reads the policy directory
named by ``--policy.path`` (LeRobot's own ``parser.get_path_arg``) itself:

1. ``train_config.json``'s ``env`` section, when the policy was trained on a lerobot_grasp env
   (our trainer, or ``lerobot-train`` with env evaluation): ``action_mode``, ``obs_type``,
   ``image_size`` -- and its env type, which must be this one;
2. else ``config.json``'s features: camera inputs -> ``pixels_state`` at their size (``pixels``
   when the state is the robot's proprioception alone, no object state); the action
   dimension -> the action mode (8 -> ``joint_pos``: the datasets' and robot's joint targets).

The same goes for the state layout: a LeRobot ``Robot`` (``--robot.type=sim``) has ONE state
vector, so as the sim robot's env (``--robot.env.type`` on the command line) the object state is
appended to ``observation.state`` (``state_layout=joined``, like the ``panda_ros2`` robot); a
policy that reads ``observation.state`` + ``observation.environment_state`` then gets them back
from the env's preprocessor (``get_env_processors``), which LeRobot runs around the policy.

Without a policy to follow (``lerobot-train --policy.type=...``), a dataset named by
``--dataset.root`` says it: a sim-robot recording (joined state, named actions) gives the state
layout and the action mode.  ``--teleop.type=grasp_keyboard_ee|grasp_gamepad`` drives
``ee_delta_pos_yaw`` (``--teleop.action_mode``) when ``--robot.env.action_mode`` is not given.

Only plain JSON is read (never a pickle); a path that is not a local folder (a Hub repo id) is
looked up in the local Hub cache only.  A field set on the command line that contradicts the
policy raises one line naming the flag.
"""

from __future__ import annotations

import json
from pathlib import Path

from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE

from lerobot_grasp.envs.robot import ACTION_MODES, action_dim, robot_state_dim

_FIELDS = ("action_mode", "obs_type", "image_size")
_MODE_BY_DIM = {action_dim(m): m for m in reversed(ACTION_MODES)}  # 8 -> joint_pos


def _policy_dir() -> Path | None:
    from lerobot.configs import parser

    path = parser.get_path_arg("policy")
    if not path:
        return None
    if Path(path).is_dir():
        return Path(path)
    try:  # a Hub repo id: only what is already cached (no network while parsing a config)
        from huggingface_hub import snapshot_download

        return Path(snapshot_download(path, local_files_only=True, allow_patterns=["*.json"]))
    except Exception:
        return None


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def declared_by_policy(env_type: str, policy_dir: Path) -> tuple[dict, str]:
    """What the policy in ``policy_dir`` was trained with: ({field: value}, where it was read)."""
    train = _read_json(policy_dir / "train_config.json") or {}
    env = train.get("env") or {}
    cfg = _read_json(policy_dir / "config.json") or {}
    inputs = cfg.get("input_features") or {}
    layout = "split" if OBS_ENV_STATE in inputs else None
    if env.get("type") in ("grasp_cube", "stack_blocks"):
        if env["type"] != env_type:
            raise ValueError(
                f"the policy at {policy_dir} was trained on --env.type={env['type']}, not {env_type}: "
                f"pass --env.type={env['type']}"
            )
        out = {k: env[k] for k in _FIELDS if env.get(k) is not None}
        out["policy_state_layout"] = env.get("state_layout") or layout or "split"
        return out, f"{policy_dir / 'train_config.json'}"
    out: dict = {"policy_state_layout": layout}
    action = (cfg.get("output_features") or {}).get("action") or {}
    if action.get("shape"):
        mode = _MODE_BY_DIM.get(int(action["shape"][0]))
        if mode is not None:
            out["action_mode"] = mode
    images = {k: v for k, v in (cfg.get("input_features") or {}).items() if k.startswith("observation.images.")}
    state = (inputs.get(OBS_STATE) or {}).get("shape")
    if images:
        # cameras + proprioception only (no object state, none joined into the state): ``pixels``
        proprio_only = (OBS_ENV_STATE not in inputs and state and "action_mode" in out
                        and int(state[0]) == robot_state_dim(out["action_mode"]))
        out["obs_type"] = "pixels" if proprio_only or (OBS_ENV_STATE not in inputs and not state) else "pixels_state"
        if out["obs_type"] == "pixels":
            out["policy_state_layout"] = "split"
        shape = next(iter(images.values())).get("shape") or []
        if len(shape) == 3:
            out["image_size"] = int(shape[-1])
    elif cfg.get("input_features"):
        out["obs_type"] = "state"
    if out.get("policy_state_layout") is None and state and "action_mode" in out:
        # One state vector with the object state appended: recorded from a LeRobot Robot.
        joined = robot_state_dim(out["action_mode"]) + _task_cls(env_type).env_state_dim
        out["policy_state_layout"] = "joined" if int(state[0]) == joined else "split"
    return out, f"{policy_dir / 'config.json'}"


def _task_cls(env_type: str):
    from lerobot.envs.configs import EnvConfig

    return EnvConfig.get_choice_class(env_type).TASK_CLS


def _declared_by_type() -> tuple[dict, str]:
    """A scripted expert named by ``--policy.type`` drives one action mode."""
    from lerobot.configs import PreTrainedConfig, parser

    from lerobot_grasp.policies.common import ScriptedExpertConfigMixin

    name = parser.get_type_arg("policy")
    try:
        cls = PreTrainedConfig.get_choice_class(name) if name else None
    except KeyError:
        return {}, ""
    if cls is None or not issubclass(cls, ScriptedExpertConfigMixin):
        return {}, ""
    return {"action_mode": cls.ACTION_MODE, "policy_state_layout": "split"}, f"--policy.type={name}"


def _declared_by_dataset(env_type: str) -> tuple[dict, str]:
    """What a dataset named by ``--dataset.root`` was recorded with (``lerobot-train`` without a policy path).

    A dataset recorded from the sim robot (``lerobot-rollout`` / ``lerobot-record --robot.type=sim``)
    has one joined ``observation.state`` ending in the task's object-state names, and named actions.
    """
    from lerobot.configs import parser

    from lerobot_grasp.envs.names import action_mode_of

    root = parser.parse_arg("dataset.root")
    info = _read_json(Path(root) / "meta" / "info.json") if root else None
    features = (info or {}).get("features") or {}
    if not features:
        return {}, ""
    out: dict = {}
    mode = action_mode_of((features.get("action") or {}).get("names"))
    if mode is not None:
        out["action_mode"] = mode
    names = list((features.get(OBS_STATE) or {}).get("names") or [])
    env_names = list(_task_cls(env_type).env_state_names)
    if OBS_ENV_STATE not in features and len(names) > len(env_names) and names[-len(env_names):] == env_names:
        out["policy_state_layout"] = "joined"
    return out, f"{Path(root) / 'meta' / 'info.json'}"


#: Our end-effector teleoperators (``lerobot_grasp.teleop``): they drive a Cartesian action mode.
_EE_TELEOPS = ("grasp_keyboard_ee", "grasp_gamepad")


def _declared_by_teleop() -> str | None:
    """The action mode ``--teleop.type=grasp_keyboard_ee|grasp_gamepad`` drives (None for other teleops)."""
    from lerobot.configs import parser

    if parser.get_type_arg("teleop") not in _EE_TELEOPS:
        return None
    return parser.parse_arg("teleop.action_mode") or "ee_delta_pos_yaw"


def resolve_from_policy(env_cfg) -> None:
    """Fill ``env_cfg``'s unset action_mode / obs_type / image_size from the policy, else the defaults."""
    from lerobot.configs import parser

    policy_dir = _policy_dir()
    declared, source = declared_by_policy(env_cfg.type, policy_dir) if policy_dir else _declared_by_type()
    if not declared:  # no policy to follow: a dataset on the command line (lerobot-train) says it
        declared, source = _declared_by_dataset(env_cfg.type)
    declared = {k: v for k, v in declared.items() if v is not None}
    policy_layout = declared.pop("policy_state_layout", None)
    if declared.get("obs_type") == "state":  # the cameras' size means nothing to a state policy
        declared.pop("image_size", None)
    for name, value in declared.items():
        given = getattr(env_cfg, name)
        if given is None:
            setattr(env_cfg, name, value)
        elif given != value and not (name == "obs_type" and value == "state"):
            # (cameras on top of a state policy's inputs are fine: e.g. recording its rollouts as video)
            raise ValueError(
                f"--env.{name}={given}, but the policy ({source}) was trained with {name}={value}: "
                f"drop --env.{name} or pass --env.{name}={value}"
            )
    # A LeRobot Robot carries one state vector: as the sim robot's env, the object state joins it.
    as_robot = parser.parse_arg("robot.env.type") == env_cfg.type
    if env_cfg.action_mode is None and as_robot:  # driven by an end-effector teleoperator of ours
        env_cfg.action_mode = _declared_by_teleop()
    if env_cfg.action_mode is None:
        env_cfg.action_mode = env_cfg.DEFAULT_ACTION_MODE
    if env_cfg.obs_type is None:
        env_cfg.obs_type = "state"
    if env_cfg.image_size is None:
        env_cfg.image_size = 128
    if env_cfg.state_layout is None:
        env_cfg.state_layout = "joined" if as_robot or policy_layout == "joined" else "split"
    #: The env's preprocessor splits a joined state for a policy that reads the two features.
    env_cfg.split_state_for_policy = env_cfg.state_layout == "joined" and policy_layout == "split"
