import os
import tempfile

os.environ.setdefault("MUJOCO_GL", "egl")

# Hub: the tests (and the CLIs they start) talk to the project's own Hub-protocol server on
# 127.0.0.1 (tests/hub_server.py), never to the internet. huggingface_hub reads these at import.
from hub_server import HubServer  # noqa: E402

HUB = HubServer().start()
os.environ.update({
    "HF_ENDPOINT": HUB.url,
    "HF_TOKEN": "hf_test_token_not_a_secret",
    "HF_HUB_DISABLE_XET": "1",
    "HF_HUB_DISABLE_TELEMETRY": "1",
    "HF_HUB_DISABLE_PROGRESS_BARS": "1",
    "HF_HOME": tempfile.mkdtemp(prefix="lerobot_grasp_hf_home_"),
})
os.environ.pop("HF_HUB_OFFLINE", None)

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
