"""Safety layer (property-style), runner fidelity to the env, watchdog, and the MCAP dry run."""

import numpy as np
import pytest

from deploy_helpers import DT, T0, make_env
from lerobot_grasp.deploy.config import AdapterConfig, SafetyConfig
from lerobot_grasp.deploy.bridge import sim_state_messages
from lerobot_grasp.deploy.commands import parse_positions
from lerobot_grasp.deploy.export import load_policy, reference_action
from lerobot_grasp.deploy.mcap_io import RosMcapWriter, iter_mcap
from lerobot_grasp.deploy.runner import DeployRunner, LoadedPolicy
from lerobot_grasp.deploy.safety import SafetyFilter
from lerobot_grasp.envs.scene import FINGER_RANGE, HOME_QPOS, JOINT_LOWER, JOINT_UPPER, JOINT_VEL_LIMIT

from test_deploy_export import POLICY

DT_TICK = 0.02


def _check(out, prev, grip, cfg):
    assert np.all(np.isfinite(out))
    assert np.all(out >= JOINT_LOWER + cfg.joint_margin - 1e-12) and np.all(out <= JOINT_UPPER - cfg.joint_margin + 1e-12)
    assert np.all(np.abs(out - prev) <= JOINT_VEL_LIMIT * cfg.velocity_scale * DT_TICK + 1e-12)
    assert FINGER_RANGE[0] <= grip <= FINGER_RANGE[1]


@pytest.mark.parametrize("smoothing", [0.0, 0.5])
def test_no_command_leaves_the_limits(smoothing):
    rng = np.random.default_rng(1)
    cfg = SafetyConfig(smoothing=smoothing, velocity_scale=0.8)
    f = SafetyFilter(cfg, DT_TICK)
    f.start(np.array([5.0, -5, 5, 1, -5, 9, 9]), 0.5)  # starts outside the limits: clipped in
    prev = f.last_arm.copy()
    specials = [np.nan, np.inf, -np.inf, 1e308, -1e308]
    for k in range(5000):
        kind = k % 5
        if kind == 0:
            target = rng.uniform(-20, 20, 7)  # adversarial: far outside the limits
        elif kind == 1:
            target = np.where(rng.random(7) < 0.3, rng.choice(specials, 7), rng.normal(size=7))
        elif kind == 2:
            target = JOINT_UPPER + rng.uniform(0, 1, 7)  # pinned against a limit
        elif kind == 3:
            target = rng.normal(size=rng.integers(0, 9))  # wrong shape
        else:
            target = prev + rng.normal(scale=0.5, size=7)
        grip = rng.choice([np.nan, np.inf, -1.0, 0.02, 5.0])
        q_meas = [None, np.full(7, np.nan), rng.uniform(-4, 4, 7)][rng.choice(3, p=[0.2, 0.2, 0.6])]
        out, g, _held = f(target, grip, fresh=bool(rng.random() < 0.8), q_measured=q_meas)
        _check(out, prev, g, cfg)
        prev = out


def test_hold_on_stale_or_nan():
    cfg = SafetyConfig()
    f = SafetyFilter(cfg, DT_TICK)
    q = HOME_QPOS.copy()
    f.start(q, 0.04)
    out, _, held = f(q + 0.01, 0.04, fresh=True, q_measured=q)
    assert not held and np.allclose(out, q + 0.01)
    for _ in range(50):
        out, _, held = f(q + 1.0, 0.0, fresh=False)
        assert held
    np.testing.assert_allclose(out, q)  # steered back to the last measured position, and stays
    out, g, held = f(np.full(7, np.nan), np.nan, fresh=True, q_measured=q)
    assert held and np.allclose(out, q) and g == 0.04


def _rollout_recording(path, steps=40, seed=2):
    """A PPO rollout in the env, recorded as the robot's topics; returns the env's joint targets."""
    policy, _ = load_policy(POLICY)
    env = make_env()
    obs, _ = env.reset(seed=[seed])
    cfg = AdapterConfig()
    targets = []
    with RosMcapWriter(path) as w:
        for k in range(steps):
            t = T0 + k * DT
            for topic, rtype, m in sim_state_messages(env, cfg, t):
                w.write(topic, rtype, m, t)
            a = reference_action(policy, [obs["agent_pos"].astype(np.float32), obs["environment_state"].astype(np.float32)])
            obs, *_ = env.step(a)
            targets.append(env.controller.arm_target[0].copy())
    env.close()
    return np.array(targets)


def test_runner_reproduces_the_env_targets_and_dry_run(tmp_path):
    """Replayed at the policy's rate, the runner's commands are the env controller's joint targets."""
    from lerobot_grasp.deploy.export import export_policy
    from lerobot_grasp.scripts.deploy import AdapterArgs, DeployConfig, PolicyArgs, deploy

    rec = tmp_path / "rec.mcap"
    targets = _rollout_recording(rec)
    export_policy(POLICY, tmp_path / "exp", formats=("onnx",))
    out = tmp_path / "cmds.mcap"
    import pathlib

    cfg_path = pathlib.Path(__file__).resolve().parents[1] / "configs" / "deploy_panda_ros2.yaml"
    result = deploy(DeployConfig(policy=PolicyArgs(str(tmp_path / "exp"), "onnx"), adapter=AdapterArgs(str(cfg_path)),
                                 source=f"mcap:{rec}", rate_hz=25.0, dry_run_out=str(out)))
    assert result["policy_steps"] == len(targets) and result["holds"] == 0 and not result["errors"]
    arm = [m for topic, _t, _l, m in iter_mcap(out) if topic == "/panda_arm_controller/joint_trajectory"]
    assert len(arm) == len(targets)
    names = [f"panda_joint{i}" for i in range(1, 8)]
    sent = np.array([parse_positions(m, names) for m in arm])
    np.testing.assert_allclose(sent, targets, atol=1e-5)
    assert arm[0].points[0].time_from_start.nanosec == 40_000_000 and arm[0].header.stamp.sec == 0
    actions = [m for topic, _t, _l, m in iter_mcap(out) if topic == "/lerobot_grasp/action"]
    assert len(actions) == len(targets) and len(actions[0].data) == 5
    # A 50 Hz loop on this 25 Hz recording: the policy still runs at its 25 Hz, on the same
    # observations (schedules follow the joint-state stamps, not a tick count).
    result = deploy(DeployConfig(policy=PolicyArgs(str(tmp_path / "exp"), "onnx"), adapter=AdapterArgs(str(cfg_path)),
                                 source=f"mcap:{rec}", rate_hz=50.0, dry_run_out=str(tmp_path / "cmds50.mcap")))
    assert result["policy_steps"] == len(targets)
    acts50 = [m.data for topic, _t, _l, m in iter_mcap(tmp_path / "cmds50.mcap") if topic == "/lerobot_grasp/action"]
    np.testing.assert_allclose(np.array(acts50), np.array([m.data for m in actions]), atol=1e-6)


def test_adversarial_policy_and_watchdog_through_the_runner(tmp_path):
    """Random / huge / NaN policy outputs and a data outage: every command stays within the limits."""
    rng = np.random.default_rng(3)
    specials = np.array([np.nan, np.inf, -np.inf, 1e9, -1e9])

    def wild(state, env_state):
        a = rng.uniform(-50, 50, 5)
        if rng.random() < 0.3:
            a[rng.integers(5)] = rng.choice(specials)
        return a

    policy = LoadedPolicy(wild, {"observation.state": (26,), "observation.environment_state": (10,)}, 5, "ee_delta_pos_yaw", 25.0, "wild")
    cfg = AdapterConfig()
    runner = DeployRunner(policy, cfg, rate_hz=50.0, mode="interpolate")
    env = make_env()
    env.reset(seed=[4])
    prev = None
    sent = []
    for k in range(200):
        t = T0 + k * 20_000_000
        outage = 80 <= k < 120  # no data for 0.8 s: the watchdog must hold
        if not outage:
            runner.push([(topic, m, t) for topic, _r, m in sim_state_messages(env, cfg, t)])
        cmds = runner.tick(t)
        arm = parse_positions(cmds[0][2], cfg.robot.joint_names)
        by_topic = {topic: m for topic, _r, m in cmds}
        if cfg.commands.gripper.topic in by_topic:  # sent on policy steps and holds
            grip = by_topic[cfg.commands.gripper.topic].points[0].positions[0]
        elif prev is None:
            grip = 0.04
        if prev is not None:
            _check(arm, prev, grip, SafetyConfig(velocity_scale=cfg.safety.velocity_scale, joint_margin=cfg.safety.joint_margin))
        prev = arm
        sent.append(arm)
        env.sim.frame_skip = 4
        env.controller.track(np.asarray(arm)[None], np.array([grip]), 4 * env.sim.model.opt.timestep)
        env.sim.step()
    assert runner.stats.holds >= 35  # the outage ticks past the 0.1 s watchdog
    held = np.array(sent[90:120])
    assert np.allclose(held, held[-1])  # holding still while the data is stale
    env.close()
    runner.close()


def test_rate_and_mode_must_fit_the_policy():
    policy = LoadedPolicy(lambda s, e: np.zeros(5), {"observation.state": (26,), "observation.environment_state": (10,)},
                          5, "ee_delta_pos_yaw", 25.0, "zeros")
    with pytest.raises(ValueError, match="whole multiple of the policy's trained rate 25.0 Hz"):
        DeployRunner(policy, AdapterConfig(), rate_hz=30.0)
    with pytest.raises(ValueError, match="mode must be"):
        DeployRunner(policy, AdapterConfig(), rate_hz=50.0, mode="jump")
