"""Configs of the sim end-effector teleoperators (registered with LeRobot by ``lerobot_grasp.plugin``)."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.teleoperators.config import TeleoperatorConfig
from lerobot.teleoperators.gamepad.configuration_gamepad import GamepadTeleopConfig

#: Action modes an end-effector teleoperator can drive (the Cartesian ones).
EE_ACTION_MODES = ("ee_delta_pos_yaw", "ee_delta_pos", "ee_delta")
DEFAULT_ACTION_MODE = "ee_delta_pos_yaw"


def resolve_action_mode(given: str | None, teleop_type: str) -> str:
    """``given``, else the command line's ``--robot.env.action_mode``, else ``ee_delta_pos_yaw``."""
    from lerobot.configs import parser

    mode = given or parser.parse_arg("robot.env.action_mode") or DEFAULT_ACTION_MODE
    if mode not in EE_ACTION_MODES:
        raise ValueError(
            f"--teleop.type={teleop_type} drives the end effector, but the sim robot's action mode is {mode!r}: "
            f"pass --robot.env.action_mode={DEFAULT_ACTION_MODE} (or one of {EE_ACTION_MODES})"
        )
    return mode


@dataclass
class _SimEETeleopFields:
    #: The sim's action mode (its action names); unset: ``--robot.env.action_mode``, else ee_delta_pos_yaw.
    action_mode: str | None = None
    #: Fraction of the sim's largest Cartesian step (2 cm per control step) a held key / full stick gives.
    speed: float = 0.5
    #: Fraction of the sim's largest yaw step (0.1 rad per control step).
    yaw_speed: float = 0.5
    #: The gripper at connect: ``true`` open (+1), ``false`` closed (-1); latched until a gripper command.
    gripper_open: bool = True

    def _check(self) -> None:
        if not (0.0 < self.speed <= 1.0 and 0.0 < self.yaw_speed <= 1.0):
            raise ValueError(f"teleop speed and yaw_speed must be in (0, 1], got {self.speed}, {self.yaw_speed}")


@TeleoperatorConfig.register_subclass("grasp_keyboard_ee")
@dataclass
class GraspKeyboardEETeleopConfig(_SimEETeleopFields, TeleoperatorConfig):
    """Keyboard -> the sim's end-effector actions (bindings: ``lerobot_grasp.teleop.keyboard.KEY_BINDINGS``)."""

    def __post_init__(self) -> None:
        self._check()


@TeleoperatorConfig.register_subclass("grasp_gamepad")
@dataclass
class GraspGamepadTeleopConfig(_SimEETeleopFields, GamepadTeleopConfig):
    """Gamepad (LeRobot's SDL / HID reader) -> the sim's end-effector actions."""

    def __post_init__(self) -> None:
        super().__post_init__()
        self._check()
