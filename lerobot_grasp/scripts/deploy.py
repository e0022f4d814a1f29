"""``lerobot-grasp-deploy``: run an exported (or LeRobot) policy on a robot over ROS 2.

    lerobot-grasp-deploy --policy.path=outputs/export --adapter.config=configs/deploy_panda_ros2.yaml --source=dds
    lerobot-grasp-deploy --policy.path=outputs/export --source=mcap:run.mcap --dry_run_out=commands.mcap

``--source``: ``mcap:FILE`` | ``bag:PATH`` (recordings, replayed as fast as they decode) | ``dds``
(live, Cyclone DDS, no ROS install) | ``rclpy`` (a sourced ROS 2 install).  ``--dry_run_out``
writes the commands to an MCAP file instead of publishing them.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass, field

import draccus

from lerobot_grasp.scripts import run_cli


@dataclass
class PolicyArgs:
    path: str = ""
    backend: str = "torchscript"  # torchscript | onnx (export dirs); LeRobot dirs run in PyTorch


@dataclass
class AdapterArgs:
    config: str = "configs/deploy_panda_ros2.yaml"


@dataclass
class DeployConfig:
    policy: PolicyArgs = field(default_factory=PolicyArgs)
    adapter: AdapterArgs = field(default_factory=AdapterArgs)
    source: str = "dds"
    rate_hz: float = 50.0
    dry_run_out: str | None = None
    mode: str = "hold"  # hold | interpolate (between 25 Hz policy steps)
    trigger: str = "message"  # message (tick per joint state) | timer
    duration_s: float | None = None
    #: Rehearsals: the sim bridge's episode topic (reset controller state at each episode start).
    episode_topic: str | None = None
    max_episodes: int | None = None
    loopback: bool = False  # DDS on 127.0.0.1 only (nothing reachable from another interface)
    #: DDS on this one network interface (name such as eth0, or its address); the domain is
    #: $ROS_DOMAIN_ID (or domain_id in the adapter YAML). Unset: $CYCLONEDDS_URI or Cyclone's default.
    dds_interface: str | None = None
    strict: bool = False  # refuse damaged recordings instead of salvaging
    stats_out: str | None = None  # JSON summary (latency, holds, errors)
    topic_wait_s: float = 10.0


def deploy(cfg: DeployConfig) -> dict:
    from lerobot_grasp.deploy.config import AdapterConfig, TopicConfig
    from lerobot_grasp.deploy.commands import DdsSink, McapSink, RclpySink
    from lerobot_grasp.deploy.runner import DeployRunner, load_deploy_policy, run_live, run_recording
    from lerobot_grasp.deploy.sources import (
        DdsSource, RclpySource, RecordingSource, check_recording_topics, describe_dds, parse_source, wait_for_topics,
    )

    if not cfg.policy.path:
        raise ValueError("give --policy.path=DIR (a lerobot-grasp-export output or a LeRobot grasp_ppo directory)")
    kind, arg = parse_source(cfg.source)
    if cfg.loopback and cfg.dds_interface:
        raise ValueError("--loopback=true and --dds_interface are exclusive: loopback means 127.0.0.1 only")
    adapter_cfg = AdapterConfig.from_yaml(cfg.adapter.config)
    policy = load_deploy_policy(cfg.policy.path, cfg.policy.backend)
    runner = DeployRunner(policy, adapter_cfg, rate_hz=cfg.rate_hz, mode=cfg.mode)
    logging.info("policy %s: %s at %s Hz, loop at %s Hz (%s)", policy.description, policy.action_mode,
                 policy.control_freq, cfg.rate_hz, cfg.mode)
    if kind in ("mcap", "bag"):
        if not cfg.dry_run_out:
            raise ValueError("a recording source needs --dry_run_out=FILE.mcap (commands are never sent from a replay)")
        source = RecordingSource(arg, strict=cfg.strict)
        check_recording_topics(adapter_cfg, source.topic_types())
        sink = McapSink(cfg.dry_run_out)
        try:
            result = run_recording(runner, source, sink)
            if runner.stats.policy_steps == 0:
                raise ValueError(f"{arg}: {no_observation_reason(runner)}; no dry-run file was written. "
                                 "Fix the adapter config (topics, joint names, frames) or the recording")
        except BaseException:
            sink.writer.abort()
            runner.close()
            raise
        sink.close()
        logging.info("%s", source.report.summary())
    else:
        extra = {"episode": TopicConfig(cfg.episode_topic, "std_msgs/msg/String")} if cfg.episode_topic else None
        if kind == "dds":
            source = DdsSource(adapter_cfg, loopback=cfg.loopback, extra=extra, interface=cfg.dds_interface)
            logging.info("states and commands on %s", describe_dds(source.dp, cfg.loopback, cfg.dds_interface))
            wait_for_topics(source, cfg.topic_wait_s)
            sink = McapSink(cfg.dry_run_out) if cfg.dry_run_out else DdsSink(adapter_cfg, source.dp)
        else:
            source = RclpySource(adapter_cfg)
            sink = McapSink(cfg.dry_run_out) if cfg.dry_run_out else RclpySink(adapter_cfg, source.node)
        try:
            result = run_live(runner, source, sink, cfg.duration_s, cfg.trigger, episode_topic=cfg.episode_topic,
                              max_episodes=cfg.max_episodes)
        except KeyboardInterrupt:
            result = {"interrupted": True, "latency": runner.stats.latency_summary()}
        finally:
            sink.close()
            source.close()
    runner.close()
    if cfg.stats_out:
        tmp = f"{cfg.stats_out}.tmp"
        with open(tmp, "w") as f:
            json.dump(result, f, indent=2)
        os.replace(tmp, cfg.stats_out)
    logging.info("done: %s", json.dumps(result))
    return result


def no_observation_reason(runner) -> str:
    """Why a replay never produced an observation: the most frequent input error, else the stale topics."""
    errors = runner.stats.errors
    if errors:
        key = max(errors, key=errors.get)
        return f"no observation could be built from the replay ({runner.stats.messages.get(key, key).rstrip('.')}; {errors[key]} times)"
    stale = runner.stale_topics()
    if stale:
        return f"no observation could be built from the replay (no usable message on {', '.join(stale)})"
    return "no observation could be built from the replay"


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    run_cli("lerobot-grasp-deploy", lambda: deploy(draccus.parse(config_class=DeployConfig)))


if __name__ == "__main__":
    main()
