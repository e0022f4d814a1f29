"""Named components of the robot's observation and action: one list, read by every consumer.

LeRobot datasets, the LeRobot simulator descriptor (``EnvDescriptor`` state/action names), the
ROS 2 converter and the ``panda_ros2`` robot all name the same vector the same way, so a sim
recording and a real recording line up by name.

``observation.state`` (``agent_pos``, see ``PandaController.observe``)::

    joint1.pos .. joint7.pos        measured joint angles [rad]
    joint1.vel .. joint7.vel        measured joint velocities [rad/s]
    gripper.opening                 finger opening (per finger) [m]
    left_fingertip.x .. right_fingertip.z   fingertip positions, robot base frame [m]
    prev_action.<action name>       the previous action (normalised, as sent)

``action`` (normalised to [-1, 1], gripper last; see :mod:`lerobot_grasp.envs.robot`)::

    joint_pos         joint1.pos .. joint7.pos, gripper.pos
    joint_vel         joint1.vel .. joint7.vel, gripper.pos
    ee_delta          ee.dx ee.dy ee.dz ee.drx ee.dry ee.drz gripper.pos
    ee_delta_pos      ee.dx ee.dy ee.dz gripper.pos
    ee_delta_pos_yaw  ee.dx ee.dy ee.dz ee.dyaw gripper.pos
"""

from __future__ import annotations

from lerobot_grasp.envs.robot import ACTION_MODES, action_dim, robot_state_dim

#: ``robot_type`` of every dataset and descriptor of ours: sim recordings, converted ROS 2 recordings.
ROBOT_TYPE = "franka_panda"
ARM_JOINTS = tuple(f"joint{i}" for i in range(1, 8))

_ACTION_NAMES = {
    "joint_pos": [f"{j}.pos" for j in ARM_JOINTS] + ["gripper.pos"],
    "joint_vel": [f"{j}.vel" for j in ARM_JOINTS] + ["gripper.pos"],
    "ee_delta": ["ee.dx", "ee.dy", "ee.dz", "ee.drx", "ee.dry", "ee.drz", "gripper.pos"],
    "ee_delta_pos": ["ee.dx", "ee.dy", "ee.dz", "gripper.pos"],
    "ee_delta_pos_yaw": ["ee.dx", "ee.dy", "ee.dz", "ee.dyaw", "gripper.pos"],
}

#: The measured part of ``observation.state`` (everything but the previous action).
PROPRIO_NAMES = (
    [f"{j}.pos" for j in ARM_JOINTS]
    + [f"{j}.vel" for j in ARM_JOINTS]
    + ["gripper.opening"]
    + [f"{side}_fingertip.{a}" for side in ("left", "right") for a in "xyz"]
)


def action_names(action_mode: str) -> list[str]:
    if action_mode not in ACTION_MODES:
        raise ValueError(f"unknown action_mode {action_mode!r}; choose one of {ACTION_MODES}")
    names = list(_ACTION_NAMES[action_mode])
    assert len(names) == action_dim(action_mode)
    return names


def state_names(action_mode: str) -> list[str]:
    names = PROPRIO_NAMES + [f"prev_action.{n}" for n in action_names(action_mode)]
    assert len(names) == robot_state_dim(action_mode)
    return names


def action_mode_of(names) -> str | None:
    """The action mode whose action names are ``names`` (None if none)."""
    names = list(names or [])
    return next((mode for mode, known in _ACTION_NAMES.items() if known == names), None)
