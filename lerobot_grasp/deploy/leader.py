"""``--teleop.type=panda_ros2_leader``: a leader arm on ROS 2 drives ``--robot.type=panda_ros2``.

    lerobot-record --robot.type=panda_ros2 --robot.adapter_config=configs/deploy_panda_ros2.yaml \\
        --teleop.type=panda_ros2_leader --teleop.topic=/leader/joint_states \\
        --dataset.repo_id=local/panda_demos --dataset.single_task="Grasp the red cube and lift it." ...

The leader (a GELLO arm, a second Panda in gravity compensation, any node publishing joint
positions) publishes ``sensor_msgs/JointState`` (read by joint name), ``JointTrajectory`` (first
point) or ``Float64MultiArray`` (7 values in Panda order).  Each ``get_action`` returns the newest
leader sample as the follower's absolute joint targets (``joint1.pos`` .. ``joint7.pos`` [rad],
``gripper.pos`` opening per finger [m]); the follower's safety layer rate-limits and clamps them.

Leader faults never end a recording: a sample with NaN/inf, missing joints or the wrong size is
skipped (counted, its reason logged once); a leader that goes silent for ``stale_s`` holds the last
target (logged once per outage, and when it returns); one that leaves and comes back (a driver
restart) is picked up again.  Only a leader never heard from within ``connect_timeout_s`` is an error.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np
from lerobot.teleoperators.teleoperator import Teleoperator

from lerobot_grasp.deploy.config_leader import PandaRos2LeaderConfig

log = logging.getLogger(__name__)


def leader_positions(msg, cfg: PandaRos2LeaderConfig) -> tuple[np.ndarray, float | None]:
    """(7 arm positions [rad], gripper value or None) from one leader message; ValueError names the problem."""
    from lerobot_grasp.deploy.commands import parse_positions

    gripper = None
    if hasattr(msg, "position"):  # JointState
        names = list(msg.name)
        missing = [n for n in cfg.joint_names if n not in names]
        if missing:
            raise ValueError(f"JointState lacks joint(s) {missing} (has {names})")
        if len(msg.position) != len(names):
            raise ValueError(f"JointState has {len(names)} names but {len(msg.position)} positions")
        pos = np.asarray(msg.position, dtype=float)
        q = pos[[names.index(n) for n in cfg.joint_names]]
        if cfg.gripper_joint:
            if cfg.gripper_joint not in names:
                raise ValueError(f"JointState lacks the gripper joint {cfg.gripper_joint!r} (has {names}; "
                                 "--teleop.gripper_joint= (empty) uses gripper_default)")
            gripper = float(pos[names.index(cfg.gripper_joint)])
    else:
        q = parse_positions(msg, cfg.joint_names)
    if cfg.angle_unit == "deg":
        q = np.deg2rad(q)
    if not np.all(np.isfinite(q)) or (gripper is not None and not math.isfinite(gripper)):
        raise ValueError("NaN/inf in the leader's positions")
    return q, gripper


class PandaRos2Leader(Teleoperator):
    config_class = PandaRos2LeaderConfig
    name = "panda_ros2_leader"

    def __init__(self, config: PandaRos2LeaderConfig) -> None:
        super().__init__(config)
        self.config = config
        self._dp = self._reader = None
        self._last: dict[str, float] | None = None
        self._last_recv = 0.0
        self._stale = False
        self.skipped: dict[str, int] = {}  # reason -> count of leader samples skipped

    @property
    def action_features(self) -> dict:
        from lerobot_grasp.deploy.robot import ACTION_NAMES

        return {n: float for n in ACTION_NAMES}

    @property
    def feedback_features(self) -> dict:
        return {}

    @property
    def is_connected(self) -> bool:
        return self._reader is not None

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        pass

    def configure(self) -> None:
        pass

    def connect(self, calibrate: bool = True) -> None:
        from cyclonedds.sub import DataReader

        from lerobot_grasp.deploy.sources import describe_dds, dds_topic, participant, ros_qos

        if self.is_connected:
            raise RuntimeError(f"{self} is already connected")
        c = self.config
        self._dp = participant(c.domain_id, c.loopback, c.dds_interface)
        self._reader = DataReader(self._dp, dds_topic(self._dp, c.topic, c.msg_type), qos=ros_qos(c.qos, c.msg_type))
        log.info("%s: %s on %s (%s)", self, c.topic, describe_dds(self._dp, c.loopback, c.dds_interface), c.msg_type)
        deadline = time.monotonic() + c.connect_timeout_s
        while self._poll() is None:
            if time.monotonic() > deadline:
                matched = self._reader.get_subscription_matched_status().current_count
                why = (f"{matched} publisher(s) matched but no usable sample (skipped: {self.skipped or 'none'})" if matched
                       else f"no publisher of {c.msg_type} on {c.topic}, domain {self._dp.get_domain_id()}")
                self.disconnect()
                raise TimeoutError(f"{self}: no leader joint positions within {c.connect_timeout_s} s: {why}. "
                                   "Is the leader's driver running (ros2 topic echo the topic), on this ROS_DOMAIN_ID?")
            time.sleep(0.01)

    def _poll(self) -> dict[str, float] | None:
        """Take every new sample; keep the newest usable one. Returns the current action (or None)."""
        from lerobot_grasp.deploy.robot import ACTION_NAMES
        from lerobot_grasp.deploy.sources import is_valid_sample

        c = self.config
        newest = None
        for msg in self._reader.take(N=256):
            if not is_valid_sample(msg):  # the leader's writer left (driver restart): not a sample
                continue
            try:
                newest = leader_positions(msg, c)
            except ValueError as exc:
                reason = str(exc)
                if reason not in self.skipped:
                    log.warning("%s: skipping leader samples: %s", self, reason)
                self.skipped[reason] = self.skipped.get(reason, 0) + 1
        now = time.monotonic()
        if newest is not None:
            q, g = newest
            grip = c.gripper_default if g is None else g * c.gripper_scale
            self._last = {**{n: float(v) for n, v in zip(ACTION_NAMES[:-1], q)}, ACTION_NAMES[-1]: float(grip)}
            self._last_recv = now
            if self._stale:
                log.info("%s: leader samples flow again on %s", self, c.topic)
                self._stale = False
        elif self._last is not None and not self._stale and now - self._last_recv > c.stale_s:
            self._stale = True
            log.warning("%s: no leader sample on %s for %.2f s: holding the last target", self, c.topic, now - self._last_recv)
        return self._last

    @property
    def stale(self) -> bool:
        """True while the leader has been silent for over ``stale_s`` (the last target is held)."""
        return self._stale

    def get_action(self) -> dict[str, float]:
        if not self.is_connected:
            raise ConnectionError(f"{self} is not connected")
        return dict(self._poll())

    def send_feedback(self, feedback: dict) -> None:
        pass

    def disconnect(self) -> None:
        self._reader = None
        self._dp = None
