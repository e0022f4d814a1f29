"""Human teleoperators of the sim robot's end effector: ``--teleop.type=grasp_keyboard_ee`` / ``grasp_gamepad``.

LeRobot's ``SimRobot`` takes exactly the simulator's action names (``ee.dx ee.dy ee.dz ee.dyaw
gripper.pos`` for ``action_mode=ee_delta_pos_yaw``), while LeRobot's ``keyboard_ee`` / ``gamepad``
send ``delta_x delta_y delta_z gripper`` (gripper 0 close / 1 stay / 2 open) for an SO-100 frame.
These two teleoperators send the sim's names directly, in the robot base frame (x away from the
base, y to its left, z up), with a latched gripper (``gripper.pos`` -1 closed .. +1 open, as the sim
takes it). LeRobot finds the device class from the config class name (``make_device_from_device_class``).
See docs/SIM_ROBOT.md for the key bindings.
"""

from lerobot_grasp.teleop.config_teleop import GraspGamepadTeleopConfig, GraspKeyboardEETeleopConfig
from lerobot_grasp.teleop.gamepad import GraspGamepadTeleop
from lerobot_grasp.teleop.keyboard import KEY_BINDINGS, GraspKeyboardEETeleop

__all__ = [
    "KEY_BINDINGS",
    "GraspGamepadTeleop",
    "GraspGamepadTeleopConfig",
    "GraspKeyboardEETeleop",
    "GraspKeyboardEETeleopConfig",
]
