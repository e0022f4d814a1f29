"""Registers lerobot_grasp's env, policy, robot and teleoperator types with LeRobot (imported by plugin discovery)."""

from __future__ import annotations

import lerobot_grasp  # noqa: F401  (gym ids)
import lerobot_grasp.envs.configs  # noqa: F401  (grasp_cube)
import lerobot_grasp.policies.grasp_expert.configuration_grasp_expert  # noqa: F401
import lerobot_grasp.policies.grasp_ppo.configuration_grasp_ppo  # noqa: F401,E402
import lerobot_grasp.policies.grasp_vision.configuration_grasp_vision  # noqa: F401,E402
import lerobot_grasp.policies.stack_expert.configuration_stack_expert  # noqa: F401,E402
import lerobot_grasp.deploy.config_robot  # noqa: F401,E402  (--robot.type=panda_ros2)
import lerobot_grasp.teleop  # noqa: F401,E402  (--teleop.type=grasp_keyboard_ee / grasp_gamepad)
import lerobot_grasp.deploy.config_leader  # noqa: F401,E402  (--teleop.type=panda_ros2_leader)
