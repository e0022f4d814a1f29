"""A virtual wall over the table for joint-space commands (batched forward kinematics in numpy).

The Cartesian action modes keep the commanded TCP inside ``TCP_WORKSPACE``; joint-space commands
(``joint_pos``, ``joint_vel``) have no such box, and a setpoint that drives a link into the table
makes the arm slam and slide on it: contact then back-drives the wrist (12 N m joints) far past
its velocity limit, where the real arm would stop with a collision reflex.  Like the virtual
walls of Franka's Desk, :class:`TableWall` refuses setpoints that would put any robot collision
geom below the table top (plus ``margin``), unless they raise the lowest geom.

The kinematics are read off the compiled MuJoCo model (body offsets, joint axes, geom frames and
sizes), so they match the physics exactly, and evaluated for ``(N, 7)`` configurations at once.
"""

from __future__ import annotations

import mujoco
import numpy as np

from lerobot_grasp.envs.scene import FINGER_JOINT_NAMES, JOINT_NAMES

_CAPSULE, _BOX = int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_BOX)


def _quat_mat(q: np.ndarray) -> np.ndarray:
    out = np.empty(9)
    mujoco.mju_quat2Mat(out, np.asarray(q, dtype=float))
    return out.reshape(3, 3)


def _rot_z(theta: np.ndarray) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    r = np.zeros((len(theta), 3, 3))
    r[:, 0, 0], r[:, 0, 1], r[:, 1, 0], r[:, 1, 1], r[:, 2, 2] = c, -s, s, c, 1.0
    return r


class TableWall:
    """Lowest point of the robot's collision geoms for batches of arm configurations."""

    def __init__(self, model: mujoco.MjModel, table_z: float = 0.0, margin: float = 0.001) -> None:
        self.table_z, self.margin = float(table_z), float(margin)
        arm_bodies = [int(model.jnt_bodyid[model.joint(n).id]) for n in JOINT_NAMES]
        for n in JOINT_NAMES:
            jid = model.joint(n).id
            if not np.allclose(model.jnt_axis[jid], (0, 0, 1)) or not np.allclose(model.jnt_pos[jid], 0):
                raise ValueError(f"TableWall expects {n} about its body's z axis at the body origin")
        hand = model.body("hand").id
        fingers = [int(model.jnt_bodyid[model.joint(n).id]) for n in FINGER_JOINT_NAMES]
        # The chain link1..link7, hand, fingers: local offsets, parents (-1: the base), joint kinds.
        order = arm_bodies + [hand] + fingers
        index = {b: k for k, b in enumerate(order)}
        self.base = int(model.body_parentid[arm_bodies[0]])
        self.base_pos = np.zeros(3)  # link0 sits at the world origin (checked below)
        if not (np.allclose(model.body_pos[self.base], 0) and np.allclose(model.body_quat[self.base], (1, 0, 0, 0))):
            raise ValueError("TableWall expects the robot base (link0) at the world origin")
        self.pos = np.array([model.body_pos[b] for b in order])
        self.rot = np.array([_quat_mat(model.body_quat[b]) for b in order])
        self.parent = [index.get(int(model.body_parentid[b]), -1) for b in order]
        self.kind = ["hinge"] * 7 + ["fixed"] + ["slide", "slide"]
        self.slide_axis = [model.jnt_axis[model.joint(n).id].copy() for n in FINGER_JOINT_NAMES]
        # Robot geoms below link1 can't reach the table; link0 sits on it.
        geoms = [g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in index
                 and int(model.geom_bodyid[g]) != arm_bodies[0]]
        self.g_body = np.array([index[int(model.geom_bodyid[g])] for g in geoms])
        self.g_type = np.array([int(model.geom_type[g]) for g in geoms])
        if not np.all(np.isin(self.g_type, (_CAPSULE, _BOX))):
            raise ValueError("TableWall handles capsule and box robot geoms only")
        self.g_pos = np.array([model.geom_pos[g] for g in geoms])
        self.g_rot = np.array([_quat_mat(model.geom_quat[g]) for g in geoms])
        self.g_size = np.array([model.geom_size[g] for g in geoms])

    def lowest(self, q_arm: np.ndarray, fingers: np.ndarray) -> np.ndarray:
        """(N,) lowest z [m] of any robot geom at arm joints ``q_arm`` (N, 7), finger opening (N,)."""
        n = len(q_arm)
        wpos = np.empty((len(self.pos), n, 3))
        wrot = np.empty((len(self.pos), n, 3, 3))
        for k in range(len(self.pos)):
            p = self.parent[k]
            ppos = np.broadcast_to(self.base_pos, (n, 3)) if p < 0 else wpos[p]
            prot = np.broadcast_to(np.eye(3), (n, 3, 3)) if p < 0 else wrot[p]
            rot = prot @ self.rot[k]
            pos = ppos + prot @ self.pos[k]
            if self.kind[k] == "hinge":
                rot = rot @ _rot_z(q_arm[:, k])
            elif self.kind[k] == "slide":
                axis = self.slide_axis[k - 8]
                pos = pos + (rot @ axis) * fingers[:, None]
            wpos[k], wrot[k] = pos, rot
        gr = wrot[self.g_body] @ self.g_rot[:, None]  # (G, N, 3, 3)
        gp = wpos[self.g_body] + np.einsum("gnij,gj->gni", wrot[self.g_body], self.g_pos)
        zc = gp[..., 2]
        z_axis = gr[..., 2, :]  # world z row of each geom's rotation: (G, N, 3)
        half_len = self.g_size[:, 1][:, None]
        cap = zc - np.abs(z_axis[..., 2]) * half_len - self.g_size[:, 0][:, None]
        box = zc - np.einsum("gnk,gk->gn", np.abs(z_axis), self.g_size)
        low = np.where((self.g_type == _CAPSULE)[:, None], cap, box)
        return low.min(axis=0)

    def allowed(self, q_new: np.ndarray, q_old: np.ndarray, fingers: np.ndarray) -> np.ndarray:
        """(N,) bool: moving the setpoint from ``q_old`` to ``q_new`` is allowed (above the wall,
        or raising the lowest geom when already below it)."""
        low_new = self.lowest(q_new, fingers)
        floor = self.table_z + self.margin
        return (low_new >= floor) | (low_new >= self.lowest(q_old, fingers) - 1e-9)
