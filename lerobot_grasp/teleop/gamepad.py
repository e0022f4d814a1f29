"""``--teleop.type=grasp_gamepad``: drive the sim robot's end effector with a gamepad.

LeRobot's gamepad reader (SDL through pygame, or ``--teleop.hidapi_fallback=true``) gives the
sticks and triggers; this teleoperator maps them to the sim's actions in the robot base frame:

* left stick: up = +x (away from the base), left = +y;
* right stick: up = +z, left/right = yaw (counter-clockwise / clockwise);
* left / right trigger: close / open the gripper (latched).
"""

from __future__ import annotations

from lerobot.teleoperators.gamepad.teleop_gamepad import GamepadTeleop

from lerobot_grasp.teleop.common import SimEECommand
from lerobot_grasp.teleop.config_teleop import GraspGamepadTeleopConfig, resolve_action_mode

_DEADZONE = 0.1


def right_stick_x(controller) -> float:
    """The right stick's horizontal axis in [-1, 1], right positive (SDL or HID reader; 0 if unknown)."""
    sdl = getattr(controller, "controller", None)
    if sdl is not None and getattr(controller, "running", False):
        import pygame

        value = sdl.get_axis(pygame.CONTROLLER_AXIS_RIGHTX)
        value = value / (32768.0 if value < 0 else 32767.0)
    else:
        value = float(getattr(controller, "right_x", 0.0) or 0.0)
    return value if abs(value) >= _DEADZONE else 0.0


class GraspGamepadTeleop(GamepadTeleop):
    config_class = GraspGamepadTeleopConfig
    name = "grasp_gamepad"

    def __init__(self, config: GraspGamepadTeleopConfig):
        config.use_gripper = True
        super().__init__(config)
        self.right_stick_axis = "y"  # vertical right stick -> z; its horizontal axis -> yaw
        mode = resolve_action_mode(config.action_mode, self.name)
        self.command = SimEECommand(mode, config.speed, config.yaw_speed, config.gripper_open)

    @property
    def action_features(self) -> dict:
        return dict.fromkeys(self.command.names, float)

    def connect(self, calibrate: bool = True) -> None:
        self.command.gripper = self.command.initial_gripper
        super().connect(calibrate)

    def get_action(self) -> dict[str, float]:
        if self.gamepad is None:
            from lerobot.utils.errors import DeviceNotConnectedError

            raise DeviceNotConnectedError(f"{self} is not connected. Run `.connect()` first.")
        self.gamepad.update()
        dx, dy, dz = self.gamepad.get_deltas()  # left stick up -> +x, left -> +y; right stick up -> +z
        self.command.set_gripper(self.gamepad.gripper_command())
        return self.command.action(dx, dy, dz, -right_stick_x(self.gamepad))
