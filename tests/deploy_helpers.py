"""Shared pieces of the deployment tests: sim rollouts written as real ROS 2 MCAP recordings."""

from __future__ import annotations

import numpy as np

from lerobot_grasp.deploy.config import AdapterConfig
from lerobot_grasp.deploy.bridge import sim_state_messages
from lerobot_grasp.deploy.commands import command_messages
from lerobot_grasp.deploy.mcap_io import RosMcapWriter
from lerobot_grasp.envs.robot import normalize_joint_pos
from lerobot_grasp.envs.configs import GraspCubeEnv

T0 = 1_700_000_000_000_000_000
DT = 40_000_000  # 25 Hz


def make_env(action_mode="ee_delta_pos_yaw", level=3):
    return GraspCubeEnv(action_mode=action_mode).make_batched(1, num_threads=1, curriculum_level=level)


def joint_pos_rollout(path, cfg: AdapterConfig, steps=30, seed=3, t0=T0, camera_size=None):
    """A joint_pos episode whose actions the servos follow exactly (slow sine targets), recorded with
    the commands a runner would send; returns the env observations and actions per step."""
    env = make_env("joint_pos")
    obs, _ = env.reset(seed=[seed])
    q0 = obs["agent_pos"][0, :7].copy()
    records, actions = [], []
    own = not isinstance(path, RosMcapWriter)
    w = RosMcapWriter(path) if own else path
    if True:
        for k in range(steps):
            t = t0 + k * DT
            records.append({key: v[0].copy() for key, v in obs.items()})
            if camera_size is not None:  # the front camera as a JPEG CompressedImage
                import cv2

                from lerobot_grasp.deploy.ros2_types import CompressedImage, Header, ns_to_stamp

                img = env.render_cameras(cameras=("front",), size=camera_size)["front"][0]
                records[-1]["front"] = img  # the image goes before the joint state (the trigger)
                ok, jpg = cv2.imencode(".jpg", img[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 95])
                w.write("/camera/front/image_raw/compressed", "sensor_msgs/msg/CompressedImage",
                        CompressedImage(header=Header(stamp=ns_to_stamp(t)), format="jpeg", data=jpg.tobytes()), t)
            for topic, rtype, m in sim_state_messages(env, cfg, t):
                w.write(topic, rtype, m, t)
            target = q0 + 0.05 * np.sin(0.2 * k) * np.ones(7)
            a = np.concatenate([normalize_joint_pos(target), [np.cos(0.3 * k)]])
            actions.append(a)
            obs, *_ = env.step(a[None])
            fingers = float(env.controller.gripper_command[0])
            for topic, rtype, m in command_messages(cfg, env.controller.arm_target[0], fingers, 0.04):
                w.write(topic, rtype, m, t + 1_000_000)
    if own:
        w.close()
    env.close()
    return records, np.array(actions)


def jittered_recording(path, cfg: AdapterConfig, hz=50.0, seconds=5.0, jitter_s=0.001, seed=0, gap=None,
                       nan_at=(), t0=T0, delta=0.01):
    """A robot recording written by the ``mcap_ros2`` writer (not ours): ``joint_states`` at ``hz``
    with uniform +-``jitter_s`` stamp jitter, the cube pose with each state, and an arm command
    published 1-3 ms after each state ("in response": target = that state's q + ``delta``).

    State k has q = Q0 + 1e-4 k, so a converted frame's action and state identify their step.
    ``gap=(k0, k1)`` drops states k0..k1-1 (and their commands); ``nan_at`` puts a NaN in those
    states' positions.  Returns the number of states written.
    """
    from mcap_ros2.writer import Writer

    from lerobot_grasp.deploy.ros2_types import msgdef

    rng = np.random.default_rng(seed)
    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    names = list(cfg.robot.joint_names) + list(cfg.robot.finger_joint_names)
    n = int(round(hz * seconds))
    with open(path, "wb") as f:
        w = Writer(f)
        sch = {t: w.register_msgdef(t, msgdef(t)) for t in ("sensor_msgs/msg/JointState", "geometry_msgs/msg/PoseStamped",
                                                             "trajectory_msgs/msg/JointTrajectory")}
        for k in range(n):
            if gap is not None and gap[0] <= k < gap[1]:
                continue
            t = t0 + int(round(k * 1e9 / hz + rng.uniform(-jitter_s, jitter_s) * 1e9))
            stamp = {"sec": t // 1_000_000_000, "nanosec": t % 1_000_000_000}
            q = q0 + 1e-4 * k
            pos = q.tolist() + [0.02, 0.02]
            if k in nan_at:
                pos[3] = float("nan")
            w.write_message(cfg.object_pose.topic, sch["geometry_msgs/msg/PoseStamped"],
                            {"header": {"stamp": stamp, "frame_id": cfg.robot.base_frame},
                             "pose": {"position": {"x": 0.5, "y": 0.0, "z": 0.02},
                                      "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}}, t, t)
            w.write_message(cfg.joint_states.topic, sch["sensor_msgs/msg/JointState"],
                            {"header": {"stamp": stamp, "frame_id": ""}, "name": names, "position": pos,
                             "velocity": [0.0] * 9, "effort": []}, t, t)
            tc = t + int(rng.uniform(1e6, 3e6))
            w.write_message(cfg.commands.arm.topic, sch["trajectory_msgs/msg/JointTrajectory"],
                            {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
                             "joint_names": list(cfg.robot.joint_names),
                             "points": [{"positions": (q + delta).tolist(), "velocities": [], "accelerations": [],
                                         "effort": [], "time_from_start": {"sec": 0, "nanosec": 20_000_000}}]}, tc, tc)
        w.finish()
    return n
