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
