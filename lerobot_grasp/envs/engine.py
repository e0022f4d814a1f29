"""Batched physics: N simulations of one MJCF stepped in MuJoCo's C thread pool.

A thin layer over :class:`mujoco.batch.Batch` (MuJoCo >= 4.0): every simulation is one row of
``mjSTATE_INTEGRATION`` (time, qpos, qvel, act, warm start, ctrl, ...), stepped by C threads that
never take the GIL, with results bit-identical to a loop over single ``MjData`` at any thread
count.  The engine knows nothing about tasks: it offers live numpy views of state and derived
fields, per-simulation model parameters (for domain randomisation and for parking objects), and
per-simulation rendering.
"""

from __future__ import annotations

import os
import threading

import mujoco
import numpy as np
from mujoco.batch import Batch, SimulationError

__all__ = ["BatchedSim", "SimulationError", "default_num_threads"]


def default_num_threads(num_envs: int) -> int:
    """Threads for ``num_envs`` simulations: the usable cores (split between the torchrun ranks of
    this host), never more threads than envs; ``LEROBOT_GRASP_THREADS`` overrides."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - non-Linux
        cores = os.cpu_count() or 1
    env_override = os.environ.get("LEROBOT_GRASP_THREADS")
    if env_override:
        cores = max(1, int(env_override))
    else:  # under torchrun the ranks of one host share its cores
        cores = max(1, cores // int(os.environ.get("LOCAL_WORLD_SIZE", "1")))
    return max(1, min(cores, num_envs))


class BatchedSim:
    """``num_envs`` simulations of ``model``; ``frame_skip`` physics steps per :meth:`step`."""

    def __init__(
        self,
        model: mujoco.MjModel,
        num_envs: int,
        frame_skip: int,
        num_threads: int | None = None,
    ) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        if frame_skip < 1:
            raise ValueError(f"frame_skip must be >= 1, got {frame_skip}")
        self.model = model
        self.num_envs = int(num_envs)
        self.frame_skip = int(frame_skip)
        self.num_threads = num_threads or default_num_threads(num_envs)
        self._batch: Batch | None = Batch(model, nsim=self.num_envs, nthread=self.num_threads)
        self._lock = threading.Lock()
        b = self._batch
        b.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
        # Live views of the state rows (writable) ...
        self.qpos = b.bind("qpos")
        self.qvel = b.bind("qvel")
        self.ctrl = b.bind("ctrl")
        #: Actuator activations: the arm servos' integrated setpoints (``intvelocity``).
        self.act = b.bind("act")
        self.qacc_warmstart = b.bind("qacc_warmstart")
        self.time = b.bind("time")
        # ... and of derived fields (read-only, refreshed after every call).
        self.site_xpos = b.bind("site_xpos")
        self.site_xmat = b.bind("site_xmat")
        self.sensordata = b.bind("sensordata")
        b.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
        self._render_scratch: dict = {}

    # ------------------------------------------------------------------ stepping
    @property
    def batch(self) -> Batch:
        if self._batch is None:
            raise RuntimeError("BatchedSim is closed")
        return self._batch

    def step(self, ids: np.ndarray | None = None) -> None:
        """Advance by ``frame_skip`` physics steps with the current ``ctrl``.

        Afterwards positions, velocities, site poses and position/velocity sensors describe the
        new state; contact-force sensors describe the last physics substep (as with ``mj_step``).
        """
        with self._lock:
            self.batch.step(ids, nstep=self.frame_skip, stage=mujoco.mjtStage.mjSTAGE_VEL)

    def forward(self, ids: np.ndarray | None = None) -> None:
        """Recompute position/velocity-dependent fields (after writing qpos/qvel)."""
        with self._lock:
            self.batch.forward(ids, stage=mujoco.mjtStage.mjSTAGE_VEL)

    def reset(self, ids: np.ndarray) -> None:
        """Reset the selected simulations to the model defaults (no forward)."""
        with self._lock:
            self.batch.reset(ids, stage=mujoco.mjtStage.mjSTAGE_NONE)

    # ------------------------------------------------------------------ parameters
    def expand(self, name: str) -> np.ndarray:
        """Per-simulation values of a model field, ``(num_envs, ...)``, writable."""
        return self.batch.expand(name)

    def set_const(self, ids: np.ndarray | None = None) -> None:
        with self._lock:
            self.batch.set_const(ids)

    def get_model(self, sim: int, model: mujoco.MjModel | None = None) -> mujoco.MjModel:
        return self.batch.get_model(sim, model)

    # ------------------------------------------------------------------ rendering
    def render(
        self,
        ids: np.ndarray | list[int],
        camera: str,
        height: int,
        width: int,
        fast: bool = False,
    ) -> np.ndarray:
        """Render ``camera`` for the selected simulations: ``(len(ids), H, W, 3)`` uint8."""
        return self.render_cameras(ids, (camera,), height, width, fast=fast)[camera]

    def render_cameras(self, ids, cameras, height: int, width: int, fast: bool = True) -> dict[str, np.ndarray]:
        """Render every camera of ``cameras`` for the selected simulations: ``{camera: (len(ids), H, W, 3)}``.

        Per simulation the model parameters and kinematics are set once for all cameras.
        ``fast`` (policy cameras): no multisampling and no mirror pass for reflective materials --
        4x faster on a software GL (Mesa llvmpipe: 10.8 -> 2.7 ms per 128x128 image), 1.1/255 mean
        pixel difference; shadows and lighting stay (``benchmarks/bench_render.py``).
        """
        key = (height, width, fast)
        scratch = self._render_scratch.get(key)
        if scratch is None:
            model = self.get_model(0)
            if fast:
                model.vis.quality.offsamples = 0
            scratch = {
                "model": model,
                "data": mujoco.MjData(model),
                "renderer": mujoco.Renderer(model, height=height, width=width),
                "cams": {},
            }
            if fast:
                scratch["renderer"].scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
            self._render_scratch[key] = scratch
        model, data, renderer = scratch["model"], scratch["data"], scratch["renderer"]
        cams = scratch["cams"]
        for cam in cameras:
            if cam not in cams:
                cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, cam)
                if cam_id < 0:
                    raise ValueError(f"no camera {cam!r} in the model")
                c = mujoco.MjvCamera()
                c.type, c.fixedcamid = mujoco.mjtCamera.mjCAMERA_FIXED, cam_id
                cams[cam] = c
        expanded = self._expanded_fields()
        ids = np.asarray(ids, dtype=np.int64)
        out = {cam: np.empty((len(ids), height, width, 3), dtype=np.uint8) for cam in cameras}
        for k, sim in enumerate(ids):
            for name, values in expanded.items():  # per-simulation parameters (sizes, colours)
                getattr(model, name)[...] = values[sim]
            data.qpos[:] = self.qpos[sim]
            data.qvel[:] = self.qvel[sim]
            mujoco.mj_kinematics(model, data)
            mujoco.mj_camlight(model, data)
            for cam in cameras:
                renderer.update_scene(data, camera=cams[cam])
                renderer.render(out=out[cam][k])
        return out

    def _expanded_fields(self) -> dict[str, np.ndarray]:
        """Model fields with per-simulation values (``expand``ed), by MjModel attribute name."""
        return {k: v for k, v in self.batch._expanded.items() if not k.startswith("opt.")}

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        """Stop the thread pool and free renderers; idempotent."""
        for scratch in self._render_scratch.values():
            scratch["renderer"].close()
        self._render_scratch.clear()
        with self._lock:
            # Drop the live views before the batch that owns their memory.
            for name in ("qpos", "qvel", "ctrl", "act", "qacc_warmstart", "time", "site_xpos", "site_xmat", "sensordata"):
                setattr(self, name, None)
            self._batch = None

    @property
    def closed(self) -> bool:
        return self._batch is None

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass
