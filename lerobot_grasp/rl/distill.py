"""DAgger distillation (WIP, issue 17): the state PPO teacher labels the camera student's own states.

Each iteration the batched env (``obs_type=pixels``, visual randomisation) is driven by the
student -- or, with probability ``beta`` (decaying from 1), by the teacher -- for
``steps_per_iter`` steps; every visited state is stored with the *teacher's* action on the env's
privileged state (``privileged_observation()``); the student is then fitted to the aggregated
data (Ross et al. 2011).  The student never sees the cube pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE


@dataclass
class DistillSettings:
    num_envs: int = 16
    steps_per_iter: int = 32
    iterations: int = 100
    epochs_per_iter: int = 2
    batch_size: int = 256
    buffer_size: int = 100_000
    beta_decay_iters: int = 20  # beta = max(0, 1 - iteration / this)
    seed: int = 0


class Buffer:
    """Aggregated DAgger data: uint8 images per camera, robot state, teacher action (a ring)."""

    def __init__(self, cap: int, cams: dict[str, tuple], state_dim: int, action_dim: int) -> None:
        self.cap, self.n, self.i = cap, 0, 0
        self.img = {c: np.zeros((cap, *shape), np.uint8) for c, shape in cams.items()}
        self.state = np.zeros((cap, state_dim), np.float32)
        self.action = np.zeros((cap, action_dim), np.float32)

    def add(self, images: dict[str, np.ndarray], state: np.ndarray, action: np.ndarray) -> None:
        k = len(state)
        idx = (self.i + np.arange(k)) % self.cap
        for c, v in images.items():
            self.img[c][idx] = v
        self.state[idx], self.action[idx] = state, action
        self.i, self.n = int((self.i + k) % self.cap), min(self.cap, self.n + k)

    def batch(self, idx: np.ndarray) -> dict[str, torch.Tensor]:
        out = student_batch({"pixels": {c: v[idx] for c, v in self.img.items()}, "agent_pos": self.state[idx]})
        out[ACTION] = torch.from_numpy(self.action[idx])
        return out


def student_batch(obs: dict) -> dict[str, torch.Tensor]:
    """An env observation as the student reads it: LeRobot's own env preprocessing (what
    ``lerobot-eval`` feeds the policy), so training and evaluation inputs are the same."""
    from lerobot.envs.utils import preprocess_observation

    return preprocess_observation(obs)


@torch.no_grad()
def teacher_actions(teacher, env) -> np.ndarray:
    priv = env.privileged_observation()
    batch = {OBS_STATE: torch.from_numpy(priv["agent_pos"]).float(),
             OBS_ENV_STATE: torch.from_numpy(priv["environment_state"]).float()}
    return teacher.select_action(batch).numpy()


def dagger(env, teacher, student, s: DistillSettings, optimizer, on_iteration=None) -> list[dict]:
    """Run ``s.iterations`` of DAgger on ``env`` (a batched ``obs_type=pixels`` env, autoreset on)."""
    rng = np.random.default_rng(s.seed)
    space = env.single_observation_space
    cams = {c: sub.shape for c, sub in space["pixels"].spaces.items()}
    buf = Buffer(s.buffer_size, cams, space["agent_pos"].shape[0], env.action_dim)
    obs, _ = env.reset(seed=s.seed)
    history = []
    for it in range(s.iterations):
        beta = max(0.0, 1.0 - it / max(1, s.beta_decay_iters))
        student.eval()
        for _ in range(s.steps_per_iter):
            label = teacher_actions(teacher, env)
            buf.add(obs["pixels"], obs["agent_pos"].astype(np.float32), label)
            act = student.select_action(student_batch(obs)).numpy()
            use_teacher = rng.random(env.num_envs) < beta
            act = np.where(use_teacher[:, None], label, act)
            obs, _r, _term, _trunc, _info = env.step(act)
        student.train()
        losses = []
        for _ in range(max(1, s.epochs_per_iter * buf.n // s.batch_size)):
            loss, _ = student.forward(buf.batch(rng.integers(0, buf.n, min(s.batch_size, buf.n))))
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            losses.append(loss.item())
        row = {"iteration": it, "beta": beta, "buffer": buf.n, "loss": float(np.mean(losses))}
        history.append(row)
        if on_iteration is not None:
            on_iteration(row)
    return history
