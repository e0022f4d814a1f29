"""Visual domain randomisation, per env, batch-first: lights, colours, cameras, image noise.

What a camera policy must not overfit to varies per episode in every env of the batch:

* lights: each light's intensity (diffuse) and direction;
* colours: the table's material, the floor, each task object (the cube stays red-ish);
* cameras: each camera's position, orientation and field of view (a camera on the robot -- the
  wrist camera -- a quarter of the position/rotation jitter: a rigid mount);
* image noise: Gaussian pixel noise of a per-episode strength.

Every parameter is a *band* ``(inner, outer)`` of deviation from the scene's nominal value,
drawn with a random sign: ``train`` draws deviations in ``[0, outer]``; ``heldout`` draws them in
``(train outer, heldout outer]`` -- values a policy trained on ``train`` has never seen (the
presets are disjoint by construction, not by chance).  Draws come from the env's counter-based
keys (:mod:`lerobot_grasp.envs.rng`): env ``i`` of a batch seeded ``s`` looks like a single env
seeded ``s + i``.  Physics is untouched (only visual fields: lights, materials, geom colours and
cameras, which the physics never reads).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import mujoco
import numpy as np

from lerobot_grasp.envs import rng

#: Stream ids of the draws (disjoint from the tasks' streams, which are small integers).
_STREAM = 9000


@dataclass(frozen=True)
class VisualRandomization:
    """Bands ``(inner, outer)`` of deviation from nominal (relative unless a unit is given)."""

    light_intensity: tuple[float, float] = (0.0, 0.0)  # relative, per light
    light_direction_deg: tuple[float, float] = (0.0, 0.0)  # tilt of each light's direction
    table_color: tuple[float, float] = (0.0, 0.0)  # relative, per RGB channel of the table material
    floor_color: tuple[float, float] = (0.0, 0.0)  # relative, per RGB channel
    object_color: tuple[float, float] = (0.0, 0.0)  # relative, per RGB channel of each task object
    camera_position_m: tuple[float, float] = (0.0, 0.0)  # per axis, each camera
    camera_rotation_deg: tuple[float, float] = (0.0, 0.0)  # about a random axis, each camera
    camera_fovy_deg: tuple[float, float] = (0.0, 0.0)
    image_noise_std: tuple[float, float] = (0.0, 0.0)  # Gaussian pixel noise, 0-255 scale (not signed)

    def __post_init__(self) -> None:
        for f in fields(self):
            lo, hi = getattr(self, f.name)
            if not 0.0 <= lo <= hi:
                raise ValueError(f"visual randomization {f.name}: need 0 <= inner <= outer, got ({lo}, {hi})")

    @property
    def is_identity(self) -> bool:
        return all(getattr(self, f.name)[1] == 0.0 for f in fields(self))


TRAIN = VisualRandomization(
    light_intensity=(0.0, 0.35), light_direction_deg=(0.0, 20.0), table_color=(0.0, 0.3), floor_color=(0.0, 0.4),
    object_color=(0.0, 0.15), camera_position_m=(0.0, 0.02), camera_rotation_deg=(0.0, 2.0),
    camera_fovy_deg=(0.0, 3.0), image_noise_std=(0.0, 4.0),
)
#: Beyond every training band (disjoint): for generalisation tests only.
HELDOUT = VisualRandomization(
    light_intensity=(0.35, 0.55), light_direction_deg=(20.0, 30.0), table_color=(0.3, 0.45), floor_color=(0.4, 0.6),
    object_color=(0.15, 0.25), camera_position_m=(0.02, 0.035), camera_rotation_deg=(2.0, 3.5),
    camera_fovy_deg=(3.0, 5.0), image_noise_std=(4.0, 8.0),
)
VISUAL_PRESETS = {"none": VisualRandomization(), "train": TRAIN, "heldout": HELDOUT}


def _band(u_mag: np.ndarray, u_sign: np.ndarray, band: tuple[float, float], signed: bool = True) -> np.ndarray:
    lo, hi = band
    mag = lo + (hi - lo) * u_mag
    return np.where(u_sign < 0.5, -mag, mag) if signed else mag


def _rotate(vec: np.ndarray, axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues: rotate ``vec`` (n, k, 3) about unit ``axis`` (n, k, 3) by ``angle`` (n, k)."""
    c, s = np.cos(angle)[..., None], np.sin(angle)[..., None]
    return vec * c + np.cross(axis, vec) * s + axis * np.sum(axis * vec, axis=-1, keepdims=True) * (1 - c)


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], axis=-1)


class VisualRandomizer:
    """Draws and writes one episode's visual parameters for the resetting envs of a batch."""

    def __init__(self, sim, model: mujoco.MjModel, preset: VisualRandomization, object_geoms: list[str]) -> None:
        self.p = preset
        self.sim = sim
        self.noise_std = np.zeros(sim.num_envs)
        if preset.is_identity:
            self.active = False
            return
        self.active = True
        gid = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in ("floor", *object_geoms)]
        if min(gid) < 0:
            raise ValueError(f"visual randomization: geoms {['floor', *object_geoms]} not all in the model")
        self.floor, self.objects = gid[0], np.array(gid[1:], dtype=np.int64)
        mat = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_MATERIAL, "table")
        self.table_mat = mat
        # nominal values, and the writable per-env fields
        self.nom = {name: getattr(model, name).copy() for name in
                    ("light_diffuse", "light_dir", "cam_pos", "cam_quat", "cam_fovy", "mat_rgba", "geom_rgba")}
        self.f = {name: sim.expand(name) for name in self.nom}
        self.nlight, self.ncam = model.nlight, model.ncam
        #: A camera on the robot (the wrist camera) sits in a rigid mount: a quarter of the position
        #: and rotation jitter of a camera on a tripod (a larger shift puts it inside the hand).
        self.cam_scale = np.where(model.cam_bodyid == 0, 1.0, 0.25)

    def reset(self, ids: np.ndarray, keys: np.ndarray, episodes: np.ndarray) -> None:
        if not self.active or len(ids) == 0:
            return
        p, n, L, C = self.p, len(ids), self.nlight, self.ncam
        no = len(self.objects)
        u = rng.uniform(keys, episodes, _STREAM, 7 * L + 12 + 6 * no + 13 * C + 1)  # every column below, once
        it = iter(range(u.shape[1]))

        def take(k):
            cols = [next(it) for _ in range(k)]
            return u[:, cols]

        def signed(k, band):
            return _band(take(k), take(k), band)

        f, nom = self.f, self.nom
        # lights
        f["light_diffuse"][ids] = np.clip(nom["light_diffuse"][None] * (1 + signed(L, p.light_intensity))[..., None], 0, 1)
        tilt = np.deg2rad(_band(take(L), take(L), p.light_direction_deg, signed=False))
        axis = _unit(take(L * 3).reshape(n, L, 3) - 0.5)
        f["light_dir"][ids] = _unit(_rotate(np.broadcast_to(nom["light_dir"], (n, L, 3)), axis, tilt))
        # colours (RGB only; alpha kept)
        if self.table_mat >= 0:
            rgba = np.broadcast_to(nom["mat_rgba"], (n, *nom["mat_rgba"].shape)).copy()
            rgba[:, self.table_mat, :3] *= 1 + signed(3, p.table_color)
            f["mat_rgba"][ids] = np.clip(rgba, 0, 1)
        else:
            take(6)
        geom = np.broadcast_to(nom["geom_rgba"], (n, *nom["geom_rgba"].shape)).copy()
        geom[:, self.floor, :3] *= 1 + signed(3, p.floor_color)
        geom[:, self.objects, :3] *= 1 + signed(3 * no, p.object_color).reshape(n, no, 3)
        f["geom_rgba"][ids] = np.clip(geom, 0, 1)
        # cameras
        sc = self.cam_scale
        f["cam_pos"][ids] = nom["cam_pos"][None] + signed(3 * C, p.camera_position_m).reshape(n, C, 3) * sc[None, :, None]
        axis = _unit(take(3 * C).reshape(n, C, 3) - 0.5)
        ang = np.deg2rad(_band(take(C), take(C), p.camera_rotation_deg, signed=False)) * sc[None]
        dq = np.concatenate([np.cos(ang / 2)[..., None], axis * np.sin(ang / 2)[..., None]], axis=-1)
        f["cam_quat"][ids] = _quat_mul(dq, np.broadcast_to(nom["cam_quat"], (n, C, 4)))
        f["cam_fovy"][ids] = nom["cam_fovy"][None] + signed(C, p.camera_fovy_deg)
        self.noise_std[ids] = _band(take(1)[:, 0], np.ones(n), p.image_noise_std, signed=False)

    def add_noise(self, images: np.ndarray, ids: np.ndarray, keys: np.ndarray, episodes: np.ndarray,
                  step: np.ndarray, camera: int) -> np.ndarray:
        """``images`` (n, H, W, 3) uint8 with this episode's pixel noise (deterministic per env and step)."""
        std = self.noise_std[ids]
        if not self.active or not np.any(std > 0):
            return images
        out = np.empty_like(images)
        for k, i in enumerate(ids):  # one generator per env image: reproducible, batch-size independent
            g = np.random.default_rng([int(keys[k]), int(episodes[k]), int(step[k]), camera])
            noisy = images[k].astype(np.float32) + g.standard_normal(images[k].shape, dtype=np.float32) * std[k]
            out[k] = np.clip(noisy, 0, 255).astype(np.uint8)
        return out


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)
