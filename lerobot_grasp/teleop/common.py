"""What both end-effector teleoperators share: the sim's action names from a Cartesian command."""

from __future__ import annotations

from lerobot_grasp.envs.names import action_names


class SimEECommand:
    """Turns (dx, dy, dz, dyaw) in [-1, 1] and a latched gripper into the sim's named action."""

    def __init__(self, action_mode: str, speed: float, yaw_speed: float, gripper_open: bool) -> None:
        self.action_mode = action_mode
        self.names = action_names(action_mode)
        self.speed, self.yaw_speed = speed, yaw_speed
        self.initial_gripper = 1.0 if gripper_open else -1.0
        self.gripper = self.initial_gripper

    def set_gripper(self, command: str) -> None:
        """``open`` / ``close`` latch the gripper; anything else keeps it."""
        if command == "open":
            self.gripper = 1.0
        elif command == "close":
            self.gripper = -1.0

    def action(self, dx: float, dy: float, dz: float, dyaw: float) -> dict[str, float]:
        clip = lambda v: max(-1.0, min(1.0, float(v)))  # noqa: E731
        lin = [clip(dx) * self.speed, clip(dy) * self.speed, clip(dz) * self.speed]
        yaw = clip(dyaw) * self.yaw_speed
        values = {"ee.dx": lin[0], "ee.dy": lin[1], "ee.dz": lin[2], "gripper.pos": self.gripper}
        if self.action_mode == "ee_delta_pos_yaw":
            values["ee.dyaw"] = yaw
        elif self.action_mode == "ee_delta":
            values.update({"ee.drx": 0.0, "ee.dry": 0.0, "ee.drz": yaw})
        return {name: values[name] for name in self.names}
