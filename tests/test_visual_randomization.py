"""Visual domain randomisation: per env and episode, batch = single env, physics untouched, held-out disjoint."""

from dataclasses import fields

import numpy as np
import pytest

import lerobot_grasp.plugin  # noqa: F401
from lerobot_grasp.envs.configs import GraspCubeEnv, StackBlocksEnv
from lerobot_grasp.envs.visual import HELDOUT, TRAIN


def test_heldout_bands_lie_beyond_the_training_bands():
    for f in fields(TRAIN):
        assert getattr(TRAIN, f.name)[0] == 0.0
        assert getattr(HELDOUT, f.name)[0] == getattr(TRAIN, f.name)[1] < getattr(HELDOUT, f.name)[1], f.name


def _env(preset, n, cls=GraspCubeEnv):
    return cls(obs_type="pixels", image_size=48, action_mode="ee_delta_pos_yaw",
               visual_randomization=preset).make_batched(n, num_threads=1)


@pytest.mark.parametrize("cls", [GraspCubeEnv, StackBlocksEnv])
def test_visuals_vary_per_env_physics_does_not(cls):
    plain, dr = _env("none", 3, cls), _env("train", 3, cls)
    try:
        o0, _ = plain.reset(seed=10)
        o1, _ = dr.reset(seed=10)
        np.testing.assert_array_equal(o0["agent_pos"], o1["agent_pos"])
        for cam in ("front", "wrist"):
            diff = np.abs(o0["pixels"][cam].astype(int) - o1["pixels"][cam]).mean(axis=(1, 2, 3))
            assert np.all(diff > 1.0), (cam, diff)  # every env looks different from the nominal scene
        assert np.abs(o1["pixels"]["front"][0].astype(int) - o1["pixels"]["front"][1]).mean() > 1.0
        a = np.random.default_rng(0).uniform(-1, 1, (3, plain.action_dim))
        for _ in range(5):
            p0, *_ = plain.step(a)
            p1, *_ = dr.step(a)
        np.testing.assert_array_equal(p0["agent_pos"], p1["agent_pos"])  # lights and cameras move no cube
        fov1 = dr.sim.expand("cam_fovy").copy()
        dr.reset(seed=11)
        assert np.all(dr.sim.expand("cam_fovy") != fov1)  # a new episode draws new visuals
    finally:
        plain.close()
        dr.close()


def test_batched_env_i_looks_like_a_single_env_seeded_s_plus_i():
    batch, single = _env("train", 3), _env("train", 1)
    try:
        ob, _ = batch.reset(seed=20)
        os_, _ = single.reset(seed=22)
        for cam in ("front", "wrist"):
            np.testing.assert_array_equal(ob["pixels"][cam][2], os_["pixels"][cam][0])
    finally:
        batch.close()
        single.close()


def test_heldout_draws_are_outside_the_training_range():
    env = _env("heldout", 16)
    try:
        env.reset(seed=0)
        nom_fovy = env.model.cam_fovy
        dev = np.abs(env.sim.expand("cam_fovy") - nom_fovy[None])
        assert np.all(dev >= TRAIN.camera_fovy_deg[1] - 1e-9) and np.all(dev <= HELDOUT.camera_fovy_deg[1] + 1e-9)
        light = env.sim.expand("light_diffuse")
        rel = np.abs(light / env.model.light_diffuse[None] - 1)
        unclipped = light < 1.0 - 1e-9
        assert np.all(rel[unclipped] >= TRAIN.light_intensity[1] - 1e-9)
        assert np.all((env.visual.noise_std >= TRAIN.image_noise_std[1]) & (env.visual.noise_std <= HELDOUT.image_noise_std[1]))
    finally:
        env.close()
    env = _env("train", 16)
    try:
        env.reset(seed=0)
        dev = np.abs(env.sim.expand("cam_fovy") - env.model.cam_fovy[None])
        assert np.all(dev <= TRAIN.camera_fovy_deg[1] + 1e-9)
    finally:
        env.close()


def test_unknown_preset_is_one_clear_error():
    from lerobot_grasp.envs.configs import EnvConfigError

    with pytest.raises(EnvConfigError, match="visual_randomization must be one of"):
        GraspCubeEnv(visual_randomization="wild")
