"""Real-robot recordings (MCAP / rosbag2) -> LeRobotDataset, with our sim datasets' feature names.

Features (as the GraspCube sim datasets):

* ``observation.state`` -- the env's ``agent_pos`` for ``action_mode`` (joint_pos: 29 = q 7, dq 7,
  gripper opening 1, fingertips 6, previous action 8), built by the deployment adapter, so a
  converted recording and a sim episode hold the same quantities in the same frames and units;
* ``observation.environment_state`` (10): cube position, quaternion (w >= 0), cube - TCP;
* ``observation.images.<camera>`` (video) for each camera in the adapter config;
* ``action``: joint_pos mode -- the arm command (JointTrajectory / Float64MultiArray on
  ``commands.arm``) and gripper command normalised as the env's ``joint_pos`` action; other modes
  -- the policy action our runner publishes on ``commands.action_topic``;
* ``next.done`` (true on an episode's last frame).  ``next.reward`` / ``next.success`` are not
  written: a robot recording carries no reward, and inventing one would be worse than none.

Frames sit on an ``fps`` grid on the ``joint_states`` clock: a grid point takes the joint state
nearest to it within half a period (so stamp jitter neither drops nor shifts frames), and a
frame's action is the last command sent before the next frame's state (the command sent in
response to the frame's state).  What cannot be aligned is reported, never paired
with a neighbour: a grid point without a state (``missing_frames``, ``gaps``: the episode splits
there), a state no command followed (``frames_without_own_command``: dropped, the episode
splits), NaN/inf samples (skipped, ``nan_samples_skipped``).  Episodes also split at gaps longer
than ``episode_gap_s`` or at the sim bridge's episode events.  The dataset is written to a temporary directory and moved into place
when complete.
"""

from __future__ import annotations

import json
import logging
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_grasp.deploy.adapter import TASK, ObservationAdapter
from lerobot_grasp.deploy.config import AdapterConfig, AdapterError, ClockJumpError
from lerobot_grasp.deploy.sync import msg_stamp
from lerobot_grasp.deploy.bridge import EPISODE_TOPIC
from lerobot_grasp.deploy.commands import parse_positions
from lerobot_grasp.deploy.mcap_io import RecordingError
from lerobot_grasp.deploy.sources import RecordingSource, check_recording_topics
from lerobot_grasp.datasets.features import vector_features
from lerobot_grasp.envs.names import ROBOT_TYPE
from lerobot_grasp.envs.robot import gripper_to_action, normalize_joint_pos
from lerobot_grasp.envs.scene import FINGER_RANGE
from lerobot_grasp.envs.tasks.grasp_cube import TASK_DESCRIPTION

log = logging.getLogger(__name__)


@dataclass
class ConvertOptions:
    fps: int = 25
    action_mode: str = "joint_pos"
    task: str = TASK_DESCRIPTION
    episode_gap_s: float = 1.0
    image_size: tuple[int, int] = (128, 128)
    strict: bool = False


def dataset_features(cfg: AdapterConfig, opts: ConvertOptions) -> dict:
    """The sim datasets' features (:func:`~lerobot_grasp.datasets.features.vector_features`), ``next.done`` and the cameras."""
    feats = {
        **vector_features(opts.action_mode, TASK.env_layout),
        "next.done": {"dtype": "bool", "shape": (1,), "names": None},
    }
    h, w = opts.image_size
    for cam in cfg.cameras:
        feats[f"observation.images.{cam}"] = {"dtype": "video", "shape": (h, w, 3), "names": ["height", "width", "channels"]}
    return feats


def convert(recording: str | Path, cfg: AdapterConfig, repo_id: str, root: str | Path, opts: ConvertOptions) -> dict:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from tqdm.auto import tqdm

    from lerobot_grasp.datasets.video import video_backend

    if cfg.object_pose is None:
        raise AdapterError("the adapter config has object_pose: null, but converted datasets carry "
                           "observation.environment_state (the sim datasets' features); give it the pose topic")
    root = Path(root)
    if root.exists():
        raise FileExistsError(f"{root} exists; choose a new --root (a dataset is never overwritten)")
    source = RecordingSource(recording, strict=opts.strict)
    topics = source.topic_types()
    if not topics:
        raise RecordingError(f"{recording}: no message could be read (damaged or cut before its first chunk?); "
                             "check the file, or record again")
    try:
        check_recording_topics(cfg, topics)
    except AdapterError as exc:  # one line for the command line
        raise AdapterError(str(exc).replace(":\n  ", ": ").replace("\n  ", "; ")) from None
    arm_topic = cfg.commands.arm.topic
    grip_topic = cfg.commands.gripper.topic
    if opts.action_mode == "joint_pos":
        if arm_topic not in topics:
            raise AdapterError(f"action_mode joint_pos takes actions from the arm command topic {arm_topic}, which the recording lacks (topics: {sorted(topics)})")
    elif cfg.commands.action_topic not in topics:
        raise AdapterError(f"action_mode {opts.action_mode} takes actions from {cfg.commands.action_topic}, which the recording lacks")

    adapter = ObservationAdapter(cfg, opts.action_mode, control_dt=1.0 / opts.fps, image_size=opts.image_size)
    ctl = adapter.kin.controller
    tmp_root = root.with_name(f".{root.name}.tmp")
    if tmp_root.exists():
        shutil.rmtree(tmp_root)
    ds = LeRobotDataset.create(repo_id, opts.fps, dataset_features(cfg, opts), root=tmp_root,
                               robot_type=ROBOT_TYPE, use_videos=bool(cfg.cameras), video_backend=video_backend())
    period = int(1e9 / opts.fps)
    tol = period // 2  # a grid point takes the joint state nearest to it within half a period
    state = {"g": None, "cand": None, "pending": None, "last_js": None, "frames": 0, "episodes": 0, "ep_frames": 0,
             "arm": None, "grip": None, "act": None, "skipped": 0, "fresh": True, "cmds": 0, "missing": 0,
             "gaps": [], "no_own": 0, "stale": 0, "nan": {}, "t0": None, "close": None, "close_d": None, "ready": None}

    def action_now() -> np.ndarray | None:
        if opts.action_mode == "joint_pos":
            if state["arm"] is None:
                return None
            grip = state["grip"] if state["grip"] is not None else FINGER_RANGE[1]  # open until commanded
            return np.concatenate([normalize_joint_pos(state["arm"]), [float(gripper_to_action(grip))]])
        return state["act"]

    def snapshot() -> tuple:
        return action_now(), state["cmds"]

    def note_state(stamp: int) -> None:
        """The pending frame's command window ends at the state sample (usable or not) nearest the next grid point."""
        g = state["g"]
        if g is not None and abs(stamp - g) <= tol and (state["close_d"] is None or abs(stamp - g) < state["close_d"]):
            state["close"], state["close_d"] = snapshot(), abs(stamp - g)

    def window() -> tuple:
        """The pending frame's action: the last command before the next frame's time."""
        snap = state["close"] if state["close"] is not None else snapshot()
        state["close"] = state["close_d"] = None
        return snap

    def flush(done: bool, snap: tuple) -> bool:
        """Write the pending frame with ``snap``'s action; False if it had no command of its own."""
        pend = state["pending"]
        state["pending"] = None
        if pend is None:
            return True
        obs, cmds_at = pend
        act, cmds = snap
        if act is None:
            state["skipped"] += 1
            return True
        if cmds <= cmds_at:  # no command sent in response to this state: its action is unknown
            state["no_own"] += 1
            return False
        frame = {"observation.state": obs.state.astype(np.float32),
                 "observation.environment_state": obs.env_state.astype(np.float32),
                 "action": np.clip(act, -1, 1).astype(np.float32), "next.done": np.array([done]), "task": opts.task}
        for cam, img in obs.images.items():
            frame[f"observation.images.{cam}"] = img
        if state["ready"] is not None:  # a frame is written once the next one exists (or its episode ends)
            ds.add_frame(state["ready"])
        state["ready"] = frame
        ctl.last_action[0] = np.clip(act, -1, 1)
        state["frames"] += 1
        state["ep_frames"] += 1
        return True

    def save_episode() -> None:
        if state["ready"] is not None:  # the episode's last frame: done
            state["ready"]["next.done"] = np.array([True])
            ds.add_frame(state["ready"])
            state["ready"] = None
        if state["ep_frames"]:
            ds.save_episode()
            state["episodes"] += 1
        state["ep_frames"] = 0
        state["g"] = None

    def end_episode() -> None:
        if state["cand"] is not None:
            finalize()
        flush(done=True, snap=window())
        save_episode()
        adapter.reset()
        state["arm"] = state["grip"] = state["act"] = None
        state["fresh"] = True

    def split(missing: int, at_ns: int) -> None:
        """Frames lost (a gap shorter than episode_gap_s, or a state without its command): the episode
        ends here and the next starts at the next aligned state, so no frame is paired across the hole."""
        state["missing"] += missing
        if len(state["gaps"]) < 20:
            state["gaps"].append({"t_s": round((at_ns - state["t0"]) / 1e9, 4), "missing_frames": missing})
        save_episode()

    def finalize() -> None:
        """The candidate state becomes the frame of grid point g; the previous frame gets its action."""
        trig, snap = state["cand"]
        state["cand"] = None
        if not flush(done=False, snap=window()):
            split(1, trig.stamp_ns)  # the previous frame was dropped: the episode ends before it
        obs = adapter.observation(trig)
        if obs is None:  # other topics not there (yet): no frame at this grid point
            state["stale"] += 1
            if state["ep_frames"]:
                split(1, trig.stamp_ns)
            state["g"] = None  # the grid starts again at the next usable state
            return
        if state["fresh"]:  # an episode starts at rest: previous action = hold where it is
            ctl.last_action[0] = ctl.rest_action(obs.q[None], np.array([np.mean(obs.fingers)]))[0]
            obs = adapter.observation(trig)
            state["fresh"] = False
        state["pending"] = (obs, snap[1])
        state["g"] = (state["g"] if state["g"] is not None else trig.stamp_ns) + period

    def on_state(trig, s: int) -> None:
        """A state sample at stamp ``s``; ``trig`` None for an unusable one (NaN): it is never a frame."""
        while True:
            note_state(s)
            g = state["g"]
            if g is None and trig is None:
                return
            if g is None:  # an episode's (or a split's) first frame: the grid starts here
                state["cand"] = (trig, snapshot())
                finalize()
                return
            if s < g - tol:  # between frames (a recording faster than fps)
                return
            cand = state["cand"]
            if trig is not None and s <= g + tol and (cand is None or abs(s - g) < abs(cand[0].stamp_ns - g)):
                state["cand"] = (trig, snapshot())
                return
            if cand is not None:  # the candidate was the nearest: it is the frame; s may be the next one's
                finalize()
                continue
            if s <= g + tol:  # an unusable sample; a later one may still be near enough
                return
            # no state within the tolerance of g: a gap
            missing = max(1, int(round((s - g) / period)))
            flush(done=True, snap=window())
            split(missing, g)
            state["g"] = None

    try:
        for topic, msg, t_ns in tqdm(source.messages(), desc="convert", unit="msg"):
            if topic == EPISODE_TOPIC:
                if json.loads(msg.data).get("event") == "start":
                    end_episode()
                continue
            if not _finite(msg):  # a NaN/inf sample: skipped (as the runner does), counted
                state["nan"][topic] = state["nan"].get(topic, 0) + 1
                if topic == cfg.joint_states.topic and state["g"] is not None:
                    on_state(None, msg_stamp(msg, t_ns))
                continue
            if topic == arm_topic:
                state["arm"] = _positions(msg, cfg.robot.joint_names, topic) * cfg.angle_scale
                if opts.action_mode == "joint_pos":
                    state["cmds"] += 1
                continue
            if topic == grip_topic:
                state["grip"] = float(np.mean(_positions(msg, cfg.robot.finger_joint_names, topic))) * cfg.length_scale
                continue
            if topic == cfg.commands.action_topic:
                state["act"] = np.asarray(msg.data, dtype=float)
                if opts.action_mode != "joint_pos":
                    state["cmds"] += 1
                continue
            stamp = msg_stamp(msg, t_ns)
            if state["last_js"] is not None and abs(stamp - state["last_js"]) > opts.episode_gap_s * 1e9:
                end_episode()  # a gap (or the clock going back): a new episode
                state["last_js"] = None
            try:
                adapter.push(topic, msg, t_ns)
            except ClockJumpError:
                end_episode()
                adapter.push(topic, msg, t_ns)
            if topic != cfg.joint_states.topic:
                continue
            trig = adapter.latest_trigger()
            state["last_js"] = trig.stamp_ns
            if state["t0"] is None:
                state["t0"] = trig.stamp_ns
            on_state(trig, trig.stamp_ns)
        end_episode()
        ds.finalize()
    except AdapterError as exc:  # bad content: say where (the dataset is not written)
        shutil.rmtree(tmp_root, ignore_errors=True)
        at = f" at {(state['last_js'] - state['t0']) / 1e9:.3f} s" if state["t0"] is not None and state["last_js"] is not None else ""
        raise AdapterError(f"{recording}{at}: {exc}") from None
    except BaseException:
        shutil.rmtree(tmp_root, ignore_errors=True)
        raise
    finally:
        adapter.close()
    if state["frames"] == 0:
        shutil.rmtree(tmp_root, ignore_errors=True)
        raise AdapterError(f"{recording}: no frame could be built (are the topics' stamps overlapping? {source.report.summary()})")
    tmp_root.rename(root)
    return {"episodes": state["episodes"], "frames": state["frames"], "skipped_frames_without_action": state["skipped"],
            "missing_frames": state["missing"], "gaps": state["gaps"], "frames_without_own_command": state["no_own"],
            "frames_with_stale_topics": state["stale"], "nan_samples_skipped": state["nan"],
            "recording": source.report.summary(), "root": str(root)}


def _finite(msg) -> bool:
    """False for a sample with NaN/inf values (joint states, poses, TF, commands)."""
    vals = []
    if hasattr(msg, "encoding") or hasattr(msg, "format"):  # images: decoded (and checked) by the adapter
        return True
    if hasattr(msg, "position") and hasattr(msg, "name"):  # JointState
        vals = list(msg.position) + list(msg.velocity)
    elif hasattr(msg, "pose"):  # PoseStamped
        p, o = msg.pose.position, msg.pose.orientation
        vals = [p.x, p.y, p.z, o.x, o.y, o.z, o.w]
    elif hasattr(msg, "transforms"):
        for tr in msg.transforms:
            t, r = tr.transform.translation, tr.transform.rotation
            vals += [t.x, t.y, t.z, r.x, r.y, r.z, r.w]
    elif hasattr(msg, "points"):
        for pt in msg.points:
            vals += list(pt.positions)
    elif hasattr(msg, "data") and not isinstance(msg.data, (str, bytes, bytearray)):
        try:
            vals = [float(v) for v in msg.data]
        except (TypeError, ValueError):
            return True
    return bool(np.all(np.isfinite(np.asarray(vals, dtype=float)))) if vals else True



def _positions(msg, names: list[str], topic: str) -> np.ndarray:
    try:
        return parse_positions(msg, names)
    except ValueError as exc:
        raise AdapterError(f"{topic}: {exc}; set robot.joint_names / robot.finger_joint_names in the adapter "
                           "config to the names the robot's controllers use") from None
