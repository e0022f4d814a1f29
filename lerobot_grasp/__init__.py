"""lerobot_grasp: Isaac-Lab-style manipulation RL for LeRobot, on MuJoCo.

Importing this package registers the gymnasium ids (cheap, no LeRobot import):

* ``lerobot_grasp/GraspCube-v0``
* ``lerobot_grasp/StackBlocks-v0``

LeRobot types (env types ``grasp_cube``, ``stack_blocks``, policy types ``grasp_expert``, ``stack_expert``, ...) are registered by
:mod:`lerobot_grasp.plugin`, which LeRobot's plugin discovery imports through the
``lerobot_env_grasp`` distribution with no flag (``lerobot-eval``, ``lerobot-train``, ...).
"""

from __future__ import annotations

import os

__version__ = "0.2.0"

# Offscreen rendering on machines without a display.
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

from lerobot_grasp.envs.registration import register_gym_envs  # noqa: E402

register_gym_envs()
