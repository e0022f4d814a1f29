"""``--teleop.type=grasp_keyboard_ee``: drive the sim robot's end effector from the keyboard.

Keys are held for motion (released: the hand stops); the gripper is latched. None of the keys is
one of LeRobot's recording controls (right/left arrow, Esc, n, r, q), so ``lerobot-record`` and
``lerobot-rollout`` keep those. Frame: the robot base (x away from the base, y to its left, z up).
"""

from __future__ import annotations

import logging
import threading

from lerobot.teleoperators.teleoperator import Teleoperator
from lerobot.utils.decorators import check_if_already_connected, check_if_not_connected

from lerobot_grasp.teleop.common import SimEECommand
from lerobot_grasp.teleop.config_teleop import GraspKeyboardEETeleopConfig, resolve_action_mode

logger = logging.getLogger(__name__)

#: key (pynput character, or ``Key`` name) -> (axis, sign); ``gripper`` entries latch open/close.
KEY_BINDINGS: dict[str, tuple[str, float | str]] = {
    "w": ("dx", +1.0),  # forward (away from the base)
    "s": ("dx", -1.0),  # back
    "a": ("dy", +1.0),  # left
    "d": ("dy", -1.0),  # right
    "up": ("dz", +1.0),  # up arrow: raise
    "down": ("dz", -1.0),  # down arrow: lower
    "z": ("dyaw", +1.0),  # turn the hand counter-clockwise (seen from above)
    "x": ("dyaw", -1.0),  # clockwise
    "c": ("gripper", "close"),
    "o": ("gripper", "open"),
}


def key_name(key) -> str | None:
    """A pynput key (``KeyCode`` or ``Key``) or a plain string as a binding name (``"w"``, ``"up"``)."""
    if isinstance(key, str):
        return key.lower()
    char = getattr(key, "char", None)
    if char is not None:
        return char.lower()
    name = getattr(key, "name", None)
    return name.lower() if name else None


class GraspKeyboardEETeleop(Teleoperator):
    """Keyboard end-effector teleoperator for ``--robot.type=sim --robot.env.type=grasp_cube|stack_blocks``.

    Key events come from a pynput listener where one can capture (X11, macOS, Windows); on a headless
    machine the teleoperator still connects (the hand holds still) and :meth:`press` / :meth:`release`
    feed it events, the same path the listener uses.
    """

    config_class = GraspKeyboardEETeleopConfig
    name = "grasp_keyboard_ee"

    def __init__(self, config: GraspKeyboardEETeleopConfig):
        super().__init__(config)
        self.config = config
        mode = resolve_action_mode(config.action_mode, self.name)
        self.command = SimEECommand(mode, config.speed, config.yaw_speed, config.gripper_open)
        self._pressed: set[str] = set()
        self._lock = threading.Lock()
        self._listener = None
        self._connected = False

    # ------------------------------------------------------------------ Teleoperator interface
    @property
    def action_features(self) -> dict:
        return dict.fromkeys(self.command.names, float)

    @property
    def feedback_features(self) -> dict:
        return {}

    @property
    def is_connected(self) -> bool:
        return self._connected

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        pass

    def configure(self) -> None:
        pass

    @check_if_already_connected
    def connect(self, calibrate: bool = True) -> None:
        from lerobot.utils.keyboard_input import pynput_can_capture

        self.command.gripper = self.command.initial_gripper
        if pynput_can_capture():
            from pynput import keyboard

            self._listener = keyboard.Listener(on_press=self.press, on_release=self.release)
            self._listener.start()
            logger.info("grasp_keyboard_ee: %s", bindings_help())
        else:
            logger.warning(
                "grasp_keyboard_ee: no keyboard can be captured here (no X11 display, Wayland, or headless): "
                "the hand holds still unless key events are fed in-process (press()/release())"
            )
        self._connected = True

    @check_if_not_connected
    def get_action(self) -> dict[str, float]:
        axes = {"dx": 0.0, "dy": 0.0, "dz": 0.0, "dyaw": 0.0}
        with self._lock:
            pressed = set(self._pressed)
        for key in pressed:
            axis, sign = KEY_BINDINGS[key]
            if axis != "gripper":
                axes[axis] += sign
        return self.command.action(**axes)

    def send_feedback(self, feedback: dict) -> None:
        pass

    @check_if_not_connected
    def disconnect(self) -> None:
        if self._listener is not None:
            self._listener.stop()
            self._listener = None
        with self._lock:
            self._pressed.clear()
        self._connected = False

    # ------------------------------------------------------------------ key events
    def press(self, key) -> None:
        """A key went down (a pynput key or its binding name, e.g. ``"w"``, ``"up"``)."""
        name = key_name(key)
        if name not in KEY_BINDINGS:
            return
        axis, value = KEY_BINDINGS[name]
        with self._lock:
            if axis == "gripper":
                self.command.set_gripper(value)
            else:
                self._pressed.add(name)

    def release(self, key) -> None:
        """A key went up."""
        with self._lock:
            self._pressed.discard(key_name(key))


def bindings_help() -> str:
    words = {"dx": "x", "dy": "y", "dz": "z", "dyaw": "yaw"}
    parts = []
    for key, (axis, value) in KEY_BINDINGS.items():
        parts.append(f"{key}: {value} gripper" if axis == "gripper" else f"{key}: {'+' if value > 0 else '-'}{words[axis]}")
    return ", ".join(parts)
