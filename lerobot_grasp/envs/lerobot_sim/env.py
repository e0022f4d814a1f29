"""LeRobot 0.7 simulator entry point of lerobot_grasp (loaded by LeRobot's ``envhub`` integration).

``--env.type=grasp_cube`` / ``stack_blocks`` return ``sim_settings()`` that point LeRobot's EnvHub
integration at this folder of the installed package: LeRobot then builds each batch with
:func:`vector_env_fns` -- one ``ManipulationVectorEnv`` of ``n_envs`` MuJoCo simulations stepped in
C threads, no autoreset -- instead of one gymnasium env per batch entry.  This file only forwards
to :mod:`lerobot_grasp.envs.sim`; it is part of the package, not downloaded code.
"""

from lerobot_grasp.envs.sim import make_env, sim_settings, vector_env_fns  # noqa: F401
