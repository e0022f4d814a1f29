"""The observation / action contract: named, sized components, declared once, read by every consumer.

A :class:`Layout` is an ordered list of named components (``"joint.pos"``: ``joint1.pos`` ..
``joint7.pos``, ...).  The robot's observation and action layouts are declared here (what
:meth:`PandaController.observe <lerobot_grasp.envs.robot.PandaController.observe>` writes and
``apply`` reads); each task declares its ``environment_state`` layout next to its ``observe``
(``GraspCubeTask.env_layout``, ``StackBlocksTask.env_layout``).  LeRobot datasets, the LeRobot
simulator descriptor (``EnvDescriptor`` state/action names), the ROS 2 converter and adapter, the
``panda_ros2`` robot, the scripted experts and the PPO export take names, sizes and slices from
them, so a sim recording and a real recording line up by name.

``observation.state`` (``agent_pos``, :func:`robot_layout`)::

    joint.pos        joint1.pos .. joint7.pos        measured joint angles [rad]
    joint.vel        joint1.vel .. joint7.vel        measured joint velocities [rad/s]
    gripper.opening  gripper.opening                 gripper opening (both fingers together) [m]
    fingertips       left_fingertip.x .. right_fingertip.z   fingertip positions, robot base frame [m]
    prev_action      prev_action.<action name>       the previous action (normalised, as sent)

``action`` (normalised to [-1, 1], gripper last; see :mod:`lerobot_grasp.envs.robot`)::

    joint_pos         joint1.pos .. joint7.pos, gripper.pos
    joint_vel         joint1.vel .. joint7.vel, gripper.pos
    ee_delta          ee.dx ee.dy ee.dz ee.drx ee.dry ee.drz gripper.pos
    ee_delta_pos      ee.dx ee.dy ee.dz gripper.pos
    ee_delta_pos_yaw  ee.dx ee.dy ee.dz ee.dyaw gripper.pos
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: ``robot_type`` of every dataset and descriptor of ours: sim recordings, converted ROS 2 recordings.
ROBOT_TYPE = "franka_panda"
ARM_JOINTS = tuple(f"joint{i}" for i in range(1, 8))


class Layout:
    """Ordered named components of one vector: ``Layout(("joint.pos", [names...]), ...)``.

    ``names`` (every entry, in order), ``dim``, ``slice(component)``, ``index(entry name)``, and
    :meth:`join` to assemble the vector from its parts in this order.
    """

    def __init__(self, *components: tuple[str, Sequence[str]]) -> None:
        self.components = tuple((key, tuple(entries)) for key, entries in components)
        self.names = [n for _, entries in self.components for n in entries]
        self.dim = len(self.names)
        self._slices, start = {}, 0
        for key, entries in self.components:
            self._slices[key] = slice(start, start + len(entries))
            start += len(entries)

    def slice(self, component: str) -> slice:
        if component not in self._slices:
            raise KeyError(f"no component {component!r} in this layout; it has {list(self._slices)}")
        return self._slices[component]

    def index(self, name: str) -> int:
        """Position of one entry (``"gripper.opening"``, ``"joint7.pos"``)."""
        if name not in self.names:
            raise KeyError(f"no entry {name!r} in this layout; it has {self.names}")
        return self.names.index(name)

    def join(self, *parts: np.ndarray) -> np.ndarray:
        """``(N, size)`` arrays, one per component in order -> the ``(N, dim)`` vector."""
        sizes = [len(entries) for _, entries in self.components]
        got = [p.shape[-1] for p in parts]
        if got != sizes:
            raise ValueError(f"parts of sizes {got} do not match the layout {dict(zip(self._slices, sizes))}")
        return np.concatenate(parts, axis=-1)

    def __repr__(self) -> str:
        return f"Layout({', '.join(f'{k}: {len(e)}' for k, e in self.components)})"


_ACTION_NAMES = {
    "joint_pos": [f"{j}.pos" for j in ARM_JOINTS] + ["gripper.pos"],
    "joint_vel": [f"{j}.vel" for j in ARM_JOINTS] + ["gripper.pos"],
    "ee_delta": ["ee.dx", "ee.dy", "ee.dz", "ee.drx", "ee.dry", "ee.drz", "gripper.pos"],
    "ee_delta_pos": ["ee.dx", "ee.dy", "ee.dz", "gripper.pos"],
    "ee_delta_pos_yaw": ["ee.dx", "ee.dy", "ee.dz", "ee.dyaw", "gripper.pos"],
}

#: The measured part of ``observation.state`` (everything but the previous action).
PROPRIO_LAYOUT = Layout(
    ("joint.pos", [f"{j}.pos" for j in ARM_JOINTS]),
    ("joint.vel", [f"{j}.vel" for j in ARM_JOINTS]),
    ("gripper.opening", ["gripper.opening"]),
    ("fingertips", [f"{side}_fingertip.{a}" for side in ("left", "right") for a in "xyz"]),
)
PROPRIO_NAMES = PROPRIO_LAYOUT.names


def action_names(action_mode: str) -> list[str]:
    if action_mode not in _ACTION_NAMES:
        raise ValueError(f"unknown action_mode {action_mode!r}; choose one of {tuple(_ACTION_NAMES)}")
    return list(_ACTION_NAMES[action_mode])


def robot_layout(action_mode: str) -> Layout:
    """``observation.state`` / ``agent_pos`` of ``action_mode``: what ``PandaController.observe`` writes."""
    return Layout(*PROPRIO_LAYOUT.components, ("prev_action", [f"prev_action.{n}" for n in action_names(action_mode)]))


def state_names(action_mode: str) -> list[str]:
    return robot_layout(action_mode).names


def action_mode_of(names) -> str | None:
    """The action mode whose action names are ``names`` (None if none)."""
    names = list(names or [])
    return next((mode for mode, known in _ACTION_NAMES.items() if known == names), None)
