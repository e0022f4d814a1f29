"""Plugin shim: LeRobot imports distributions named ``lerobot_env_*`` by that name.

Importing it registers every LeRobot type lerobot_grasp provides.
"""

import lerobot_grasp.plugin  # noqa: F401
