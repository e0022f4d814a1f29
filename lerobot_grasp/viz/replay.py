"""A recorded episode as a Rerun recording: 3D scene, camera videos, plots, phase markers.

The 3D scene is rebuilt from the dataset alone: the task's MuJoCo model comes from the env config
the recorder stored in ``meta/lerobot_grasp.json``; each frame's ``sim.qpos`` goes through
``mj_kinematics`` and every body that carries geometry is placed at its world pose (geometry is
logged once, statically, in the body frame).  Cameras are the dataset's own video files
(``AssetVideo`` + one ``VideoFrameReference`` per frame: nothing is decoded or re-encoded).

Entity layout::

    world/<body>/<geom>          static shapes; world/<body> gets a Transform3D per frame
    cameras/<cam>                video asset + frame references
    plots/action/<name>          Scalars per frame
    plots/joints/<name>          joint positions (observation.state)
    plots/reward/{total,<term>}  step reward and its terms (next.info reward_*)
    plots/phase/<flag>           phase flags (next.info is_*) and next.success
    events                       TextLog markers: first frame of each phase, success, done

Timelines: ``frame`` (sequence) and ``time`` (seconds, from the dataset's timestamps).

A dataset recorded by LeRobot's own tools (``lerobot-rollout`` / ``lerobot-record`` with
``--robot.type=sim``) has no ``sim.qpos`` and no sidecar, only named states (``joint1.pos`` ..,
``gripper.opening``, ``cube.x`` .. ``cube.qz``; see :mod:`lerobot_grasp.envs.names`).  The scene is
then rebuilt from those names (:func:`scene_from_named_state`): the task whose object-state names
the dataset carries gives the model, the arm joints, the fingers (half the opening each) and every
object whose pose is in the state are placed; bodies whose pose is not recorded (GraspCube's
distractors) are left out.  A dataset with neither still replays: videos + plots, no 3D scene.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from lerobot_grasp.datasets.features import INFO, QPOS, REWARD, SUCCESS

_PALETTE = {"cube": (217, 38, 31), "table": (150, 120, 90)}


def load_dataset(repo_id: str, root: Path | None):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_grasp.datasets.video import video_backend

    return LeRobotDataset(repo_id, root=root, video_backend=video_backend())


def episode_columns(ds, episode: int) -> dict[str, np.ndarray]:
    """Non-video columns of one episode as arrays (no video decoding)."""
    if not 0 <= episode < ds.meta.total_episodes:
        raise ValueError(f"episode_index {episode} out of range: the dataset has {ds.meta.total_episodes} episodes "
                         f"(0..{ds.meta.total_episodes - 1})")
    ep = ds.meta.episodes[episode]
    a, b = int(ep["dataset_from_index"]), int(ep["dataset_to_index"])
    hf = ds.hf_dataset.select(range(a, b))
    out = {}
    for key, ft in ds.meta.features.items():
        if ft["dtype"] in ("video", "image") or key not in hf.column_names:
            continue
        out[key] = np.asarray(hf[key])
    return out


def build_model(sidecar: dict):
    """The task's MuJoCo model from the recorded env config (any task registered by the plugin)."""
    import draccus
    from lerobot.envs.configs import EnvConfig

    import lerobot_grasp.plugin  # noqa: F401

    env_block = dict(sidecar.get("env") or {})
    kind = env_block.pop("type", None)
    if kind is None:
        raise ValueError("the dataset has no lerobot_grasp env config (meta/lerobot_grasp.json); "
                         "it was not recorded by lerobot-grasp-record, so there is no 3D scene to rebuild")
    env_block.pop("features", None)
    env_block.pop("features_map", None)
    env_block["obs_type"] = "state"
    cls = EnvConfig.get_choice_class(kind)
    cfg = draccus.decode(cls, env_block)
    env = cfg.make_batched(1)
    model = env.model
    env.close()
    return model


def _state_table(ds, cols) -> dict[str, np.ndarray]:
    """Every named state component of the episode (``observation.state`` and ``.environment_state``)."""
    from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE

    table = {}
    for key in (OBS_STATE, OBS_ENV_STATE):
        if key in cols:
            values = cols[key]
            names = ds.meta.features[key].get("names")
            if isinstance(names, dict):
                names = next(iter(names.values()))
            if names and len(names) == values.shape[1]:
                table.update({name: values[:, i] for i, name in enumerate(names)})
    return table


def task_env_type(state_names) -> str | None:
    """The lerobot_grasp env type whose task's object-state names are all among ``state_names``."""
    from lerobot.envs.configs import EnvConfig

    import lerobot_grasp.plugin  # noqa: F401
    from lerobot_grasp.envs.configs import ManipulationEnvConfig

    names = set(state_names)
    for kind, cls in EnvConfig.get_known_choices().items():
        if issubclass(cls, ManipulationEnvConfig) and cls.TASK_CLS is not None and set(cls.TASK_CLS.env_state_names) <= names:
            return kind
    return None


def scene_from_named_state(ds, cols):
    """``(model, qpos (n, nq), hidden bodies)`` from a dataset's named states, or None if they don't name a scene."""
    import mujoco

    table = _state_table(ds, cols)
    kind = task_env_type(table)
    if kind is None or not all(f"joint{i}.pos" in table for i in range(1, 8)):
        return None
    model = build_model({"env": {"type": kind}})
    n = len(next(iter(table.values())))
    qpos = np.tile(model.qpos0, (n, 1))
    hidden: set[int] = set()
    for j in range(model.njnt):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or ""
        adr, jtype = int(model.jnt_qposadr[j]), int(model.jnt_type[j])
        if jtype == mujoco.mjtJoint.mjJNT_FREE:
            obj = name.removesuffix("_joint")
            keys = [f"{obj}.{c}" for c in ("x", "y", "z", "qw", "qx", "qy", "qz")]
            if all(k in table for k in keys):
                qpos[:, adr:adr + 7] = np.stack([table[k] for k in keys], axis=1)
            else:
                hidden.add(int(model.jnt_bodyid[j]))
        elif f"{name}.pos" in table:
            qpos[:, adr] = table[f"{name}.pos"]
        elif name.startswith("finger_joint") and "gripper.opening" in table:
            qpos[:, adr] = table["gripper.opening"] / 2.0  # the opening is the sum of both fingers
    return model, qpos, hidden


def _log_geometry(rec, model, hidden: set[int] = frozenset()) -> list[int]:
    """Static shapes of every geom, in its body's frame; returns the bodies that carry geometry."""
    import mujoco
    import rerun as rr

    bodies = []
    for g in range(model.ngeom):
        gtype = int(model.geom_type[g])
        body = int(model.geom_bodyid[g])
        if body in hidden:
            continue
        bname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body) or f"body{body}"
        gname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
        size = model.geom_size[g]
        rgba = model.geom_rgba[g]
        color = _PALETTE.get(gname, tuple(int(255 * c) for c in rgba[:3]))
        path = f"world/{bname}/{gname}"
        w, x, y, z = model.geom_quat[g]
        rec.log(path, rr.Transform3D(translation=model.geom_pos[g], quaternion=[x, y, z, w]), static=True)
        if gtype == mujoco.mjtGeom.mjGEOM_BOX:
            shape = rr.Boxes3D(half_sizes=[size], colors=[color], fill_mode="solid")
        elif gtype == mujoco.mjtGeom.mjGEOM_CAPSULE:
            shape = rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], translations=[[0, 0, -size[1]]],
                                  colors=[color])
        elif gtype == mujoco.mjtGeom.mjGEOM_CYLINDER:
            shape = rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=[color], fill_mode="solid")
        elif gtype in (mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_ELLIPSOID):
            half = [size[0]] * 3 if gtype == mujoco.mjtGeom.mjGEOM_SPHERE else size
            shape = rr.Ellipsoids3D(half_sizes=[half], colors=[color], fill_mode="solid")
        elif gtype == mujoco.mjtGeom.mjGEOM_PLANE:
            ext = size[:2] if size[0] > 0 else (1.0, 1.0)
            shape = rr.Boxes3D(half_sizes=[[ext[0], ext[1], 0.001]], colors=[(200, 200, 200)], fill_mode="solid")
        elif gtype == mujoco.mjtGeom.mjGEOM_MESH:
            mid = model.geom_dataid[g]
            va, vn = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
            fa, fn = model.mesh_faceadr[mid], model.mesh_facenum[mid]
            shape = rr.Mesh3D(vertex_positions=model.mesh_vert[va:va + vn], triangle_indices=model.mesh_face[fa:fa + fn],
                              albedo_factor=[color])
        else:
            continue
        rec.log(path, shape, static=True)
        if body not in bodies:
            bodies.append(body)
    return bodies


def _names(ds, key: str, n: int) -> list[str]:
    names = ds.meta.features.get(key, {}).get("names")
    if isinstance(names, dict):  # {"motors": [...]}
        names = next(iter(names.values()))
    return list(names) if names and len(names) == n else [f"{key.split('.')[-1]}_{i}" for i in range(n)]


def blueprint(cameras: list[str]):
    import rerun.blueprint as rrb

    cams = [rrb.Spatial2DView(origin=f"cameras/{c}", name=c) for c in cameras]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(rrb.Spatial3DView(origin="world", name="scene"), *([rrb.Horizontal(*cams)] if cams else []),
                         row_shares=[3, 1] if cams else None),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="plots/action", name="actions"),
                rrb.TimeSeriesView(origin="plots/joints", name="joint positions"),
                rrb.TimeSeriesView(origin="plots/objects", name="object positions"),
                rrb.TimeSeriesView(origin="plots/reward", name="reward terms"),
                rrb.TimeSeriesView(origin="plots/phase", name="phases"),
                rrb.TextLogView(origin="events", name="events"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def replay_episode(repo_id: str, root: Path | None, episode: int, output: Path | None = None,
                   spawn: bool = False) -> dict:
    """Logs ``episode`` to ``output`` (.rrd, written through a temporary file) or a spawned viewer."""
    import mujoco
    import rerun as rr

    ds = load_dataset(repo_id, root)
    cols = episode_columns(ds, episode)
    side_path = Path(ds.root) / "meta" / "lerobot_grasp.json"
    sidecar = json.loads(side_path.read_text()) if side_path.exists() else {}
    hidden: set[int] = set()
    if QPOS in cols:  # recorded by lerobot-grasp-record: the exact MuJoCo state
        scene = "qpos"
        model = build_model(sidecar)
        qpos = cols[QPOS]
        if qpos.shape[1] != model.nq:
            raise ValueError(f"{QPOS} has {qpos.shape[1]} entries but the rebuilt model has nq={model.nq}: "
                             "the recorded env config does not match this lerobot_grasp version")
    else:  # recorded by LeRobot's tools: rebuilt from the named states, if they name a scene
        rebuilt = scene_from_named_state(ds, cols)
        scene = "named_state" if rebuilt else None
        model, qpos, hidden = rebuilt if rebuilt else (None, None, set())
    data = mujoco.MjData(model) if model is not None else None
    cameras = [k.split(".")[-1] for k in ds.meta.video_keys]

    rec = rr.RecordingStream("lerobot_grasp_replay", recording_id=f"{repo_id}/episode_{episode}")
    bp = blueprint(cameras)
    if output is not None:
        output = Path(output)
        output.parent.mkdir(parents=True, exist_ok=True)
        tmp = output.with_name(output.name + ".tmp")
        rec.save(tmp, default_blueprint=bp)
    elif spawn:
        rec.spawn(default_blueprint=bp)
    try:
        counts = _log_episode(rec, ds, cols, model, data, qpos, hidden, episode, cameras)
    except BaseException:
        if output is not None:
            rec.disconnect()
            tmp.unlink(missing_ok=True)
        raise
    if output is not None:
        rec.disconnect()
        tmp.replace(output)
    return {**counts, "cameras": cameras, "scene": scene, "output": str(output) if output else None}


def _log_episode(rec, ds, cols, model, data, qpos, hidden, episode: int, cameras: list[str]) -> dict:
    import mujoco
    import rerun as rr
    from lerobot.utils.constants import ACTION, OBS_STATE

    bodies = _log_geometry(rec, model, hidden) if model is not None else []
    body_names = {b: mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}" for b in bodies}
    moving = [b for b in bodies if b != 0]
    objects = [(name, values) for name, values in _state_table(ds, cols).items()
               if name.rsplit(".", 1)[-1] in ("x", "y", "z") and "_" not in name.split(".")[0]]

    ep = ds.meta.episodes[episode]
    for key in ds.meta.video_keys:
        cam = key.split(".")[-1]
        video_path = Path(ds.root) / ds.meta.get_video_file_path(episode, key)
        asset = rr.AssetVideo(path=video_path)
        rec.log(f"cameras/{cam}", asset, static=True)
    n = len(cols["frame_index"])
    ts = cols["timestamp"].astype(float)
    act = cols.get(ACTION)
    act_names = _names(ds, ACTION, act.shape[1]) if act is not None else []
    state = cols.get(OBS_STATE)
    state_names = _names(ds, OBS_STATE, state.shape[1]) if state is not None else []
    joint_idx = [i for i, s in enumerate(state_names)
                 if (s.endswith(".pos") or s == "gripper.opening") and not s.startswith("prev_action.")]
    info = cols.get(INFO)
    info_names = _names(ds, INFO, info.shape[1]) if info is not None else []
    reward_terms = [(i, s) for i, s in enumerate(info_names) if s.startswith("reward_")]
    flags = [(i, s) for i, s in enumerate(info_names) if s.startswith("is_")]
    seen: set[str] = set()
    events = 0
    for t in range(n):
        rec.set_time("frame", sequence=t)
        rec.set_time("time", duration=float(ts[t]))
        if model is not None:
            data.qpos[:] = qpos[t]
            mujoco.mj_kinematics(model, data)
        for b in moving:
            w, x, y, z = data.xquat[b]
            rec.log(f"world/{body_names[b]}", rr.Transform3D(translation=data.xpos[b], quaternion=[x, y, z, w]))
        for key in ds.meta.video_keys:
            start = float(ep[f"videos/{key}/from_timestamp"])
            rec.log(f"cameras/{key.split('.')[-1]}", rr.VideoFrameReference(seconds=start + float(ts[t])))
        if act is not None:
            for i, name in enumerate(act_names):
                rec.log(f"plots/action/{name}", rr.Scalars(float(act[t, i])))
        for i in joint_idx:
            rec.log(f"plots/joints/{state_names[i]}", rr.Scalars(float(state[t, i])))
        for name, values in objects:
            rec.log(f"plots/objects/{name}", rr.Scalars(float(values[t])))
        if REWARD in cols:
            rec.log("plots/reward/total", rr.Scalars(float(cols[REWARD][t])))
        for i, name in reward_terms:
            rec.log(f"plots/reward/{name.removeprefix('reward_')}", rr.Scalars(float(info[t, i])))
        marks = [(name, bool(info[t, i] > 0.5)) for i, name in flags]
        if SUCCESS in cols:
            marks.append(("is_success", bool(cols[SUCCESS][t])))
        for name, on in marks:
            rec.log(f"plots/phase/{name}", rr.Scalars(float(on)))
            if on and name not in seen:
                seen.add(name)
                level = "INFO" if name == "is_success" else "DEBUG"
                rec.log("events", rr.TextLog(f"frame {t}: {name.removeprefix('is_')}", level=level))
                events += 1
    rec.set_time("frame", sequence=n - 1)
    rec.log("events", rr.TextLog(f"episode {episode} ends at frame {n - 1} "
                                 f"({'success' if 'is_success' in seen else 'no success'})", level="INFO"))
    rec.flush()
    return {"frames": n, "bodies": len(moving), "events": events + 1}
