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

Frames are sampled at ``fps`` on the ``joint_states`` clock; a frame's action is the last command
sent before the next frame.  Episodes split at gaps longer than ``episode_gap_s`` or at the sim
bridge's episode events.  The dataset is written to a temporary directory and moved into place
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
    robot_type: str = ROBOT_TYPE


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

    root = Path(root)
    if root.exists():
        raise FileExistsError(f"{root} exists; choose a new --root (a dataset is never overwritten)")
    source = RecordingSource(recording, strict=opts.strict)
    topics = source.topic_types()
    check_recording_topics(cfg, topics)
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
                               robot_type=opts.robot_type, use_videos=bool(cfg.cameras), video_backend=video_backend())
    period = int(1e9 / opts.fps)
    state = {"next_t": None, "pending": None, "last_js": None, "frames": 0, "episodes": 0, "ep_frames": 0,
             "arm": None, "grip": None, "act": None, "skipped": 0, "fresh": True}

    def action_now() -> np.ndarray | None:
        if opts.action_mode == "joint_pos":
            if state["arm"] is None:
                return None
            grip = state["grip"] if state["grip"] is not None else FINGER_RANGE[1]  # open until commanded
            return np.concatenate([normalize_joint_pos(state["arm"]), [float(gripper_to_action(grip))]])
        return state["act"]

    def flush(done: bool) -> None:
        pend = state["pending"]
        if pend is None:
            return
        act = action_now()
        if act is None:
            state["skipped"] += 1
        else:
            frame = {"observation.state": pend.state.astype(np.float32),
                     "observation.environment_state": pend.env_state.astype(np.float32),
                     "action": np.clip(act, -1, 1).astype(np.float32), "next.done": np.array([done]), "task": opts.task}
            for cam, img in pend.images.items():
                frame[f"observation.images.{cam}"] = img
            ds.add_frame(frame)
            ctl.last_action[0] = np.clip(act, -1, 1)
            state["frames"] += 1
            state["ep_frames"] += 1
        state["pending"] = None

    def end_episode() -> None:
        flush(done=True)
        if state["ep_frames"]:
            ds.save_episode()
            state["episodes"] += 1
        state["ep_frames"] = 0
        state["next_t"] = None
        adapter.reset()
        state["arm"] = state["grip"] = state["act"] = None
        state["fresh"] = True

    try:
        for topic, msg, t_ns in tqdm(source.messages(), desc="convert", unit="msg"):
            if topic == EPISODE_TOPIC:
                if json.loads(msg.data).get("event") == "start":
                    end_episode()
                continue
            if topic == arm_topic:
                state["arm"] = parse_positions(msg, cfg.robot.joint_names) * cfg.angle_scale
                continue
            if topic == grip_topic:
                state["grip"] = float(np.mean(parse_positions(msg, cfg.robot.finger_joint_names))) * cfg.length_scale
                continue
            if topic == cfg.commands.action_topic:
                state["act"] = np.asarray(msg.data, dtype=float)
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
            if state["next_t"] is not None and trig.stamp_ns < state["next_t"]:
                continue
            flush(done=False)  # the previous frame gets its action (and becomes "previous action")
            obs = adapter.observation(trig)
            if obs is None:  # other topics not there yet
                continue
            if state["fresh"]:  # an episode starts at rest: previous action = hold where it is
                ctl.last_action[0] = ctl.rest_action(obs.q[None], np.array([np.mean(obs.fingers)]))[0]
                obs = adapter.observation(trig)
                state["fresh"] = False
            state["pending"] = obs
            state["next_t"] = (state["next_t"] or trig.stamp_ns) + period
            while state["next_t"] <= trig.stamp_ns:
                state["next_t"] += period
        end_episode()
        ds.finalize()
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
            "recording": source.report.summary(), "root": str(root)}
