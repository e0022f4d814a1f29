import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import lerobot_grasp  # noqa: E402,F401
from lerobot_grasp.envs.env import ManipulationEnv  # noqa: E402
from lerobot_grasp.envs.tasks.grasp_cube import GraspCubeConfig, GraspCubeTask  # noqa: E402
from lerobot_grasp.envs.vector_env import ManipulationVectorEnv  # noqa: E402


def make_single(**cfg):
    return ManipulationEnv(GraspCubeTask, GraspCubeConfig(**cfg))


def make_vec(n, **kw):
    cfg = {k: kw.pop(k) for k in list(kw) if k in GraspCubeConfig.__dataclass_fields__}
    return ManipulationVectorEnv(GraspCubeTask, GraspCubeConfig(**cfg), num_envs=n, **kw)


@pytest.fixture
def rng():
    return np.random.default_rng(0)
