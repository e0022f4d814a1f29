"""The deployment loop: observations in, policy, action -> joint targets, safety, commands out.

Control rates.  The policy runs at the rate it was trained at (``control_freq`` in
``export.json``, 25 Hz for GraspCube); the loop ticks at ``rate_hz`` (50 Hz default), which must
be a whole multiple.  On a policy tick the action goes through the env's own
:class:`~lerobot_grasp.envs.robot.PandaController` (IK on the measured joints, target lead and
workspace limits, ``MAX_TARGET_LEAD``) exactly as in simulation; in between, ``mode="hold"``
re-sends the target (what the simulated servos saw in training: a target held for one 25 Hz
period) and ``mode="interpolate"`` moves linearly towards it (smoother on arms whose controller
does not interpolate).  Every tick's command passes the :class:`SafetyFilter`.

Ticks are triggered by each new ``joint_states`` message (``trigger="message"``, the default) or by
a timer (``trigger="timer"``).  Without fresh data for ``safety.watchdog_s`` the loop keeps ticking
and the filter holds position.

Schedule.  Tick and policy times are fixed on the measurement clock (joint-state stamps), in
integer nanoseconds: tick ``k`` of an episode is at ``t0 + k * 1e9 / rate_hz`` (exact rational
arithmetic, floored to the ns), every ``decim``-th of them a policy tick, ``t0`` the stamp of the
episode's first observation.  A tick is due once a joint state stamped at or after its time has
arrived (nothing fresher at or before it can come), and it uses the *freshest joint state stamped
at or before it*: the ticks stay regular at any source rate (30 Hz .. 1 kHz, with jitter).  Missed
points (a gap in the data) are skipped, never caught up; a due policy tick takes precedence over a
later control tick.
"""

from __future__ import annotations

import gc
from fractions import Fraction
import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE

from lerobot_grasp.deploy.adapter import ObservationAdapter
from lerobot_grasp.deploy.config import AdapterConfig, AdapterError, ClockJumpError
from lerobot_grasp.deploy.commands import command_messages
from lerobot_grasp.deploy.safety import SafetyFilter

log = logging.getLogger(__name__)


# ----------------------------------------------------------------------------- policies


@dataclass
class LoadedPolicy:
    fn: object  # (*inputs in input_names' order) -> action, numpy
    input_features: dict[str, tuple]
    action_dim: int
    action_mode: str
    control_freq: float
    description: str
    #: The env type it was trained on (``export.json`` / ``train_config.json``; None: unknown).
    env_type: str | None = None
    #: What ``fn`` takes: ``(state, env_state)`` for state policies, ``(front, wrist, state)`` for the camera student.
    input_names: tuple[str, ...] = (OBS_STATE, OBS_ENV_STATE)

    def act(self, obs) -> np.ndarray:
        """The action for an adapter :class:`~lerobot_grasp.deploy.adapter.Observation`."""
        return self.fn(*(_policy_input(obs, n) for n in self.input_names))


def _policy_input(obs, name: str) -> np.ndarray:
    """One policy input of an adapter :class:`~lerobot_grasp.deploy.adapter.Observation`."""
    if name == OBS_STATE:
        return obs.state
    if name == OBS_ENV_STATE:
        return obs.env_state
    return obs.images[name.rsplit(".", 1)[-1]]  # observation.images.<camera>: uint8 HWC


def load_deploy_policy(path: str | Path, backend: str = "torchscript") -> LoadedPolicy:
    """An export directory (``export.json``; backend torchscript|onnx) or a LeRobot pretrained dir.

    State policies (grasp_ppo) read ``observation.state`` + ``observation.environment_state``; the
    camera student (grasp_vision) reads the cameras (uint8 RGB at its image size) + ``observation.state``.
    """
    path = Path(path)
    if (path / "export.json").is_file():
        from lerobot_grasp.deploy.export import ExportedPolicy

        pol = ExportedPolicy(path, backend)
        meta = pol.meta
        feats = {i["name"]: tuple(i["shape"]) for i in meta["inputs"]}
        mode, freq, env_type = meta.get("action_mode"), meta.get("control_freq"), meta.get("env_type")
        desc = f"{path} ({backend})"
        names = [i["name"] for i in meta["inputs"]]
        fn = pol
        adim = pol.action_dim
    elif (path / "config.json").is_file():
        import torch

        from lerobot_grasp.deploy.export import load_policy, vision_reference_action

        policy, env = load_policy(path)
        mode, freq, env_type = env.get("action_mode"), env.get("fps"), env.get("type")
        if policy.name == "grasp_vision":
            names = [*policy.image_keys, OBS_STATE]
            feats = {k: (*policy.config.input_features[k].shape[1:], 3) for k in policy.image_keys}
            feats[OBS_STATE] = tuple(policy.config.input_features[OBS_STATE].shape)

            def fn(*inputs):
                return vision_reference_action(policy, [np.asarray(x)[None] for x in inputs])[0]
        else:
            feats = {k: tuple(v.shape) for k, v in policy.config.input_features.items()}
            names = list(policy.obs_keys)

            def fn(*inputs):
                batch = {k: torch.as_tensor(np.asarray(x, np.float32)[None]) for k, x in zip(names, inputs)}
                return policy.select_action(batch)[0].numpy()

        desc = f"{path} (PyTorch)"
        adim = policy.action_dim
    else:
        raise FileNotFoundError(f"{path}: neither an export directory (export.json) nor a LeRobot policy (config.json)")
    if mode is None or freq is None:
        raise ValueError(f"{path}: the action mode / control rate the policy was trained with is unknown (no train_config.json env)")
    return LoadedPolicy(fn, feats, adim, mode, float(freq), desc, env_type, tuple(names))


# ----------------------------------------------------------------------------- the loop


@dataclass
class Stats:
    ticks: int = 0
    policy_steps: int = 0
    holds: int = 0
    errors: dict[str, int] = field(default_factory=dict)
    #: Errors since the last status line (what the live status shows).
    recent_errors: dict[str, int] = field(default_factory=dict)
    #: The whole first line of each error key.
    messages: dict[str, str] = field(default_factory=dict)
    latencies_ms: list[float] = field(default_factory=list)
    #: The subset of ticks that ran the policy (observation, inference, IK).
    policy_latencies_ms: list[float] = field(default_factory=list)
    #: CPU time of the runner's thread for the same spans (wall - CPU = time preempted / blocked).
    cpu_ms: list[float] = field(default_factory=list)
    #: Wall time per stage of a tick: push (adapter input), tick (observation, policy, IK, safety), send (DDS).
    breakdown: dict[str, list[float]] = field(default_factory=dict)

    def error(self, exc: Exception) -> None:
        line = str(exc).split("\n")[0]
        key = line[:160]
        self.messages[key] = line
        self.errors[key] = self.errors.get(key, 0) + 1
        self.recent_errors[key] = self.recent_errors.get(key, 0) + 1

    def take_recent_errors(self) -> dict[str, int]:
        out, self.recent_errors = self.recent_errors, {}
        return out

    def latency_summary(self) -> dict:
        out = _summary(self.latencies_ms)
        if self.policy_latencies_ms:
            out["policy_ticks"] = _summary(self.policy_latencies_ms)
        if self.cpu_ms:
            out["thread_cpu"] = _summary(self.cpu_ms)
        for key, values in self.breakdown.items():
            out[f"stage_{key}"] = _summary(values)
        return out


def _summary(values: list[float]) -> dict:
    if not values:
        return {"n": 0}
    a = np.asarray(values)
    return {"n": int(a.size), "p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99)),
            "max_ms": float(a.max()), "mean_ms": float(a.mean())}


class DeployRunner:
    def __init__(self, policy: LoadedPolicy, cfg: AdapterConfig, rate_hz: float = 50.0, mode: str = "hold") -> None:
        if mode not in ("hold", "interpolate"):
            raise ValueError(f"mode must be 'hold' or 'interpolate', got {mode!r}")
        decim = rate_hz / policy.control_freq
        if decim < 1 - 1e-9 or abs(decim - round(decim)) > 1e-6:
            raise ValueError(
                f"--rate_hz={rate_hz} must be a whole multiple of the policy's trained rate {policy.control_freq} Hz "
                "(the policy must see observations at the rate it was trained at)"
            )
        self.policy, self.cfg, self.mode = policy, cfg, mode
        self.rate_hz = rate_hz
        self.decim = int(round(decim))
        self.tick_dt = 1.0 / rate_hz
        self.policy_dt = 1.0 / policy.control_freq
        rate = Fraction(rate_hz).limit_denominator(10**6)
        self._sched_num, self._sched_den = rate.numerator, rate.denominator * 10**9
        self.tick_ns, self.policy_ns = self._off(1), self._off(self.decim)
        self._watchdog_ns = round(cfg.safety.watchdog_s * 1e9)
        cams = [k for k in policy.input_features if k.startswith("observation.images.")]
        #: A camera policy: its observations carry the images, at the size it was trained on.
        self._with_images = bool(cams)
        image_size = tuple(policy.input_features[cams[0]][:2]) if cams else None
        self.adapter = ObservationAdapter(cfg, policy.action_mode, control_dt=self.policy_dt, image_size=image_size)
        self.adapter.check_policy(policy.input_features, policy.action_dim, policy.env_type)
        self.kin = self.adapter.kin
        self.ctl = self.kin.controller
        self.safety = SafetyFilter(cfg.safety, 1.0 / rate_hz)
        self.stats = Stats()
        self.start_new_episode()
        gc.collect()
        gc.freeze()  # long-lived objects out of the collector's way: fewer pauses in the loop

    def start_new_episode(self) -> None:
        """Forget controller state; the next observation starts a fresh control episode."""
        self._need_start = True
        self._t0 = None  # the schedule's origin (stamp of the episode's first observation)
        self._k_next = self._k_policy = 0  # index of the next due tick / policy tick
        self._last_policy_T = self._last_tick_T = None
        #: (scheduled time, stamp of the joint state used, policy tick?) of the last tick that had a state.
        self.last_tick = None
        self._prev_target = None
        self._target = None
        self._gripper = None
        self._last_fresh_ns = None
        self._last_trigger_ns = None
        self._sent_gripper = None
        self.last_action = None

    def push(self, messages) -> bool:
        """Feed ``(topic, msg, recv_ns)``; True when a new joint state arrived (a tick trigger)."""
        trig = False
        js = self.cfg.joint_states.topic
        for topic, msg, recv_ns in messages:
            try:
                self.adapter.push(topic, msg, recv_ns)
            except ClockJumpError as exc:
                self.stats.error(exc)
                log.error("%s", exc)
                self.start_new_episode()
                # the message that revealed the jump is the first of the new episode (buffers are empty now)
                self.adapter.push(topic, msg, recv_ns)
            trig |= topic == js
        return trig

    def tick(self, now_ns: int):
        """One control tick: the command messages to send (None before the first observation)."""
        self.stats.ticks += 1
        obs, q_meas = None, None
        latest = self.adapter.latest_trigger()
        sel = None if latest is None else self._select(latest)
        trigger, policy_tick = None, False
        if sel is not None:
            self._last_trigger_ns = latest.stamp_ns
            T, trigger, policy_tick = sel
            try:
                if policy_tick:
                    obs = self.adapter.observation(trigger, with_images=self._with_images)
                    q_meas = None if obs is None else obs.q
                else:  # between policy steps only the joints (for the hold target) and freshness matter
                    q_meas = self.adapter.measured_q(trigger)
            except AdapterError as exc:
                self.stats.error(exc)
                obs, q_meas = None, None
            if q_meas is not None and self.adapter.age_ns(trigger.stamp_ns, now_ns) > self._watchdog_ns:
                obs, q_meas = None, None  # arrived too late to act on
            if q_meas is not None:
                self._last_fresh_ns = self.adapter.sync.local_ns(trigger.stamp_ns)  # on the receive clock
                self._last_tick_T = T
                self.last_tick = (T, trigger.stamp_ns, policy_tick)
        fresh = self._last_fresh_ns is not None and (now_ns - self._last_fresh_ns) <= self._watchdog_ns
        if self._need_start:
            if obs is None:
                return None
            self.kin.reset_controller(obs.q, obs.fingers)
            obs = self.adapter.observation(trigger, with_images=self._with_images)  # with the reset previous action
            self.safety.start(obs.q, float(np.mean(obs.fingers)))
            self._target = obs.q.copy()
            self._prev_target = obs.q.copy()
            self._gripper = float(np.mean(obs.fingers))
            self._need_start = False
            self._t0, self._k_next, self._k_policy = T, 1, self.decim
            self._last_tick_T = T
        action = None
        if obs is not None and policy_tick:
            self._last_policy_T = T
            action = np.asarray(self.policy.act(obs), dtype=float).reshape(-1)
            if action.shape == (self.policy.action_dim,) and np.all(np.isfinite(action)):
                action = np.clip(action, -1.0, 1.0)
                self.ctl.apply(action[None])
                self._prev_target = self._target
                self._target = self.ctl.arm_target[0].copy()
                self._gripper = float(self.ctl.gripper_command[0])
                self.last_action = action
                self.stats.policy_steps += 1
            else:
                self.stats.error(ValueError(f"policy output non-finite or wrong shape {action.shape}: holding"))
                fresh = False
        if self.mode == "interpolate" and self.decim > 1 and self._last_policy_T is not None:
            since = self._last_tick_T - self._last_policy_T + self.tick_ns
            frac = min(1.0, since / self.policy_ns)
            arm = self._prev_target + frac * (self._target - self._prev_target)
        else:
            arm = self._target
        arm_cmd, grip_cmd, held = self.safety(arm, self._gripper, fresh, q_meas)
        self.stats.holds += int(held)
        # The gripper command changes only on policy steps: send it then (and on every hold),
        # the arm command every tick, first.
        send_grip = action is not None or held or grip_cmd != self._sent_gripper
        self._sent_gripper = grip_cmd
        return command_messages(self.cfg, arm_cmd, grip_cmd if send_grip else None, 1.0 / self.rate_hz, action)

    def _off(self, k: int) -> int:
        """Offset (ns) of tick ``k`` from the episode's origin: exact, no float rounding."""
        return k * self._sched_den // self._sched_num

    def _index_at(self, n: int) -> int:
        """The last tick index whose time is at or before offset ``n`` (ns)."""
        k = n * self._sched_num // self._sched_den
        while self._off(k + 1) <= n:
            k += 1
        while k > 0 and self._off(k) > n:
            k -= 1
        return k

    def _select(self, latest):
        """(scheduled time, joint state to use, policy tick?) for this tick, or None (nothing new)."""
        if self._need_start or self._t0 is None:
            if latest.stamp_ns == self._last_trigger_ns:
                return None
            return latest.stamp_ns, latest, True
        n = latest.stamp_ns - self._t0
        if n >= self._off(self._k_next):  # a schedule point has passed
            k = self._index_at(n)
            kp = k - k % self.decim
            policy = kp >= self._k_policy
            if policy:
                k = kp
                self._k_policy = kp + self.decim
            self._k_next = k + 1
            T = self._t0 + self._off(k)
            return T, self.adapter.trigger_at(T) or latest, policy
        if latest.stamp_ns != self._last_trigger_ns:  # a timer tick between schedule points: freshness only
            return latest.stamp_ns, latest, False
        return None

    def wants_tick(self) -> bool:
        """Whether the newest joint state makes a tick due (its scheduled time has passed)."""
        trig = self.adapter.latest_trigger()
        if trig is None:
            return False
        if self._need_start or self._t0 is None:
            return trig.stamp_ns != self._last_trigger_ns
        return trig.stamp_ns - self._t0 >= self._off(self._k_next)

    def stale_topics(self, now_ns: int) -> list[str]:
        return self.adapter.stale_topics(now_ns)

    def close(self) -> None:
        self.adapter.close()


# ----------------------------------------------------------------------------- drivers


def run_recording(runner: DeployRunner, source, sink, progress: bool = True) -> dict:
    """Replay a recording through the runner: one tick per ``joint_states`` message."""
    from tqdm.auto import tqdm

    bar = tqdm(desc="replay", unit="msg", disable=not progress)
    for topic, msg, t_ns in source.messages():
        t0 = time.perf_counter()
        if runner.push([(topic, msg, t_ns)]) and runner.wants_tick():
            cmds = runner.tick(t_ns)
            if cmds is not None:
                sink.send(cmds, t_ns)
                runner.stats.latencies_ms.append((time.perf_counter() - t0) * 1e3)
        bar.update(1)
    bar.close()
    return {"ticks": runner.stats.ticks, "policy_steps": runner.stats.policy_steps, "holds": runner.stats.holds,
            "errors": runner.stats.errors, "latency": runner.stats.latency_summary(), "recording": source.report.summary()}


def run_live(runner: DeployRunner, source, sink, duration_s: float | None = None, trigger: str = "message",
             status_every_s: float = 1.0, episode_topic: str | None = None, max_episodes: int | None = None,
             on_status=None) -> dict:
    """Live loop over a polling source (DDS / rclpy) until ``duration_s`` or ``max_episodes`` ends."""
    period = 1.0 / runner.rate_hz
    t_start = time.monotonic()
    next_status = t_start + status_every_s
    next_timer = t_start
    window: list[float] = []
    window_ticks = 0
    episodes_done = 0
    while duration_s is None or time.monotonic() - t_start < duration_s:
        timeout = period * (1.5 if trigger == "message" else 1.0)
        if trigger == "timer":
            timeout = max(0.0, next_timer - time.monotonic())
        msgs = source.poll(timeout)
        t0 = time.perf_counter()
        c0 = time.thread_time()
        if episode_topic is not None:
            for topic, msg, _ in msgs:
                if topic == episode_topic:
                    event = json.loads(msg.data)
                    if event.get("event") == "start":
                        runner.start_new_episode()
                        runner.adapter.reset()
                    elif event.get("event") == "end":
                        episodes_done += 1
            msgs = [m for m in msgs if m[0] != episode_topic]
            if max_episodes is not None and episodes_done >= max_episodes:
                break
        triggered = runner.push(msgs)
        now = time.time_ns()
        do_tick = (triggered and runner.wants_tick()) if trigger == "message" else time.monotonic() >= next_timer
        if trigger == "message" and not msgs:
            do_tick = True  # no data for 1.5 periods: watchdog tick
        if do_tick:
            if trigger == "timer":
                next_timer += period
            steps_before = runner.stats.policy_steps
            t1 = time.perf_counter()
            cmds = runner.tick(now)
            t2 = time.perf_counter()
            if cmds is not None:
                sink.send(cmds[:1], now)  # the arm command: what the latency is measured to
                if triggered:
                    t3 = time.perf_counter()
                    for key, v in (("push", t1 - t0), ("tick", t2 - t1), ("send", t3 - t2)):
                        runner.stats.breakdown.setdefault(key, []).append(v * 1e3)
                    dt = (time.perf_counter() - t0) * 1e3
                    runner.stats.latencies_ms.append(dt)
                    runner.stats.cpu_ms.append((time.thread_time() - c0) * 1e3)
                    if runner.stats.policy_steps > steps_before:
                        runner.stats.policy_latencies_ms.append(dt)
                    window.append(dt)
                sink.send(cmds[1:], now)  # gripper (policy steps) and the action record
                window_ticks += 1
        if time.monotonic() >= next_status:
            line = status_line(runner, window_ticks / status_every_s, window)
            (on_status or log.info)(line)
            window, window_ticks = [], 0
            next_status += status_every_s
    return {"ticks": runner.stats.ticks, "policy_steps": runner.stats.policy_steps, "holds": runner.stats.holds,
            "errors": runner.stats.errors, "latency": runner.stats.latency_summary(), "episodes": episodes_done}


def status_line(runner: DeployRunner, rate: float, window: list[float], now_ns: int | None = None) -> str:
    """The live status: rate, latency, steps, holds, stale topics and the errors since the last line."""
    stale = runner.stale_topics(time.time_ns() if now_ns is None else now_ns)
    errors = runner.stats.take_recent_errors()
    line = (f"rate {rate:5.1f} Hz | obs->cmd p50 "
            f"{np.percentile(window, 50) if window else float('nan'):.3f} ms p99 "
            f"{np.percentile(window, 99) if window else float('nan'):.3f} ms | policy steps "
            f"{runner.stats.policy_steps} | holds {runner.stats.holds} | stale {' '.join(stale) or '-'}")
    if errors:
        key, n = max(errors.items(), key=lambda kv: kv[1])
        more = f" (+{len(errors) - 1} other)" if len(errors) > 1 else ""
        line += f" | bad input x{n}: {runner.stats.messages.get(key, key)}{more}"
    return line
