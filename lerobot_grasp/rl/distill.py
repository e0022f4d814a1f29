"""DAgger distillation (issue 17): the state PPO teacher labels the camera student's own states.

Each iteration runs one episode in every env of a batched ``obs_type=pixels`` env (visual
randomisation on): an env is driven for the whole episode by the teacher with probability
``beta`` (decaying from 1 to ``beta_min``), otherwise by the student. Every visited state is stored
with the *teacher's* action on the env's privileged state (``privileged_observation()``) in an
aggregated buffer, and the student is then fitted to the buffer (Ross et al. 2011). The student
never sees the cube pose; its success rate in the student-driven envs is the learning curve.

Resumable exactly: every random draw of iteration ``i`` comes from generators seeded by
``(seed, i)``, each iteration's new frames are written once to ``buffer/<i>.npz``, and a
checkpoint holds the student, its optimiser and the ring's positions, so a resumed run repeats
the uninterrupted one bit for bit (tests/test_distill.py).
"""

from __future__ import annotations

import json
import os
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE


@dataclass
class DistillSettings:
    num_envs: int = 32
    iterations: int = 60
    #: Gradient steps on the aggregated buffer after each iteration's episodes.
    updates_per_iter: int = 100
    batch_size: int = 256
    #: Frames the aggregated buffer keeps (a ring: the oldest go first).
    buffer_size: int = 150_000
    #: beta = max(beta_min, 1 - iteration / beta_decay_iters): the share of teacher-driven envs.
    beta_decay_iters: int = 8
    beta_min: float = 0.0
    #: Curriculum levels the episodes draw from (uniformly, per env).
    levels: list[int] = field(default_factory=lambda: [2, 3])
    seed: int = 0

    def validate(self, num_levels: int) -> None:
        checks = [
            (self.num_envs >= 1, "num_envs must be >= 1"),
            (self.iterations >= 1, "iterations must be >= 1"),
            (self.updates_per_iter >= 0, "updates_per_iter must be >= 0"),
            (self.batch_size >= 1, "batch_size must be >= 1"),
            (self.beta_decay_iters >= 1, "beta_decay_iters must be >= 1"),
            (0.0 <= self.beta_min <= 1.0, "beta_min must be in [0, 1]"),
            (bool(self.levels) and all(0 <= lv < num_levels for lv in self.levels),
             f"levels must be curriculum levels in [0, {num_levels - 1}], got {self.levels}"),
        ]
        for ok, msg in checks:
            if not ok:
                raise ValueError(f"distill: {msg}")

    def beta(self, iteration: int) -> float:
        return max(self.beta_min, 1.0 - iteration / self.beta_decay_iters)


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


class Buffer:
    """Aggregated DAgger data: uint8 images per camera, robot state, teacher action (a ring).

    ``total`` counts every frame ever added; frame ``g`` sits at ``g % cap`` while
    ``g >= total - cap``.
    """

    def __init__(self, cap: int, cams: dict[str, tuple], state_dim: int, action_dim: int) -> None:
        self.cap, self.total = cap, 0
        self.img = {c: np.zeros((cap, *shape), np.uint8) for c, shape in cams.items()}
        self.state = np.zeros((cap, state_dim), np.float32)
        self.action = np.zeros((cap, action_dim), np.float32)

    @property
    def n(self) -> int:
        return min(self.cap, self.total)

    def put(self, start: int, images: dict[str, np.ndarray], state: np.ndarray, action: np.ndarray) -> None:
        """Write frames ``start .. start + len(state)`` (global indices)."""
        k = len(state)
        if k > self.cap:  # only the newest cap frames of a chunk survive anyway
            images = {c: v[-self.cap:] for c, v in images.items()}
            state, action, start, k = state[-self.cap:], action[-self.cap:], start + k - self.cap, self.cap
        idx = (start + np.arange(k)) % self.cap
        for c, v in images.items():
            self.img[c][idx] = v
        self.state[idx], self.action[idx] = state, action
        self.total = max(self.total, start + k)

    def batch(self, idx: np.ndarray) -> dict[str, torch.Tensor]:
        out = student_batch({"pixels": {c: v[idx] for c, v in self.img.items()}, "agent_pos": self.state[idx]})
        out[ACTION] = torch.from_numpy(self.action[idx])
        return out


def _rng(seed: int, iteration: int, stream: int) -> np.random.Generator:
    return np.random.default_rng([seed, iteration, stream])


def _atomic_write_npz(path: Path, **arrays) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
    os.replace(tmp, path)


class DAgger:
    """The loop: ``iterate()`` runs one iteration; ``save(dir)`` / ``load(dir)`` checkpoint it.

    ``data_dir`` holds the per-iteration chunks (``<iteration:06d>.npz``); ``None`` keeps them in
    memory only (no resume).
    """

    def __init__(self, env, teacher, student, s: DistillSettings, optimizer, data_dir: Path | None = None) -> None:
        self.env, self.teacher, self.student, self.s, self.optimizer = env, teacher, student, s, optimizer
        self.data_dir = Path(data_dir) if data_dir is not None else None
        if self.data_dir is not None:
            self.data_dir.mkdir(parents=True, exist_ok=True)
        space = env.single_observation_space
        self.cams = {c: sub.shape for c, sub in space["pixels"].spaces.items()}
        self.buffer = Buffer(s.buffer_size, self.cams, space["agent_pos"].shape[0], env.action_dim)
        self.iteration, self.wall_s = 0, 0.0
        self.chunks: list[list[int]] = []  # [start, size] of every iteration's frames
        self.history: list[dict] = []
        self.episode_length = int(env._max_episode_steps)

    # ------------------------------------------------------------------ one iteration
    def _on_device(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        device = next(self.student.parameters()).device
        return {k: v.to(device, non_blocking=True) for k, v in batch.items()}

    def collect(self) -> dict:
        s, env, it = self.s, self.env, self.iteration
        rng = _rng(s.seed, it, 0)
        beta = s.beta(it)
        levels = rng.choice(np.asarray(s.levels), size=s.num_envs)
        by_teacher = rng.random(s.num_envs) < beta
        obs, _ = env.reset(seed=int(1_000_000 + s.seed * 100_003 + it * s.num_envs),
                           options={"curriculum_level": levels})
        n, T = s.num_envs, self.episode_length
        imgs = {c: np.zeros((T * n, *shape), np.uint8) for c, shape in self.cams.items()}
        states = np.zeros((T * n, self.buffer.state.shape[1]), np.float32)
        labels = np.zeros((T * n, self.buffer.action.shape[1]), np.float32)
        success, alive = np.zeros(n, bool), np.ones(n, bool)
        self.student.eval()
        for t in range(T):
            label = teacher_actions(self.teacher, env)
            sl = slice(t * n, (t + 1) * n)
            for c in self.cams:
                imgs[c][sl] = obs["pixels"][c]
            states[sl], labels[sl] = obs["agent_pos"], label
            act = label
            if not by_teacher.all():
                with torch.no_grad():
                    act = np.where(by_teacher[:, None], label, self.student.select_action(self._on_device(student_batch(obs))).cpu().numpy())
            obs, _r, term, trunc, info = env.step(act)
            success |= alive & np.asarray(info["is_success"], bool)
            alive &= ~(term | trunc)
        start = self.buffer.total
        self.buffer.put(start, imgs, states, labels)
        self.chunks.append([start, len(states)])
        if self.data_dir is not None:
            _atomic_write_npz(self.data_dir / f"{it:06d}.npz", start=np.int64(start), state=states, action=labels,
                              **{f"img_{c}": v for c, v in imgs.items()})
        row = {"iteration": it, "beta": beta, "frames": int(self.buffer.total), "buffer": self.buffer.n,
               "teacher_envs": int(by_teacher.sum())}
        stu = ~by_teacher
        row["student_success"] = float(success[stu].mean()) if stu.any() else None
        row["teacher_success"] = float(success[by_teacher].mean()) if by_teacher.any() else None
        for lv in sorted(set(s.levels)):
            m = stu & (levels == lv)
            if m.any():
                row[f"student_success_level{lv}"] = float(success[m].mean())
        return row

    def fit(self) -> float:
        s = self.s
        rng = _rng(s.seed, self.iteration, 1)
        torch.manual_seed(int(rng.integers(2**62)))  # the augmentation's draws
        self.student.train()
        losses = []
        for _ in range(s.updates_per_iter):
            idx = rng.integers(0, self.buffer.n, min(s.batch_size, self.buffer.n))
            loss, _ = self.student.forward(self._on_device(self.buffer.batch(idx)))
            self.optimizer.zero_grad()
            loss.backward()
            self.optimizer.step()
            losses.append(loss.item())
        self.student.eval()
        return float(np.mean(losses)) if losses else float("nan")

    def iterate(self) -> dict:
        t0 = time.perf_counter()
        row = self.collect()
        t1 = time.perf_counter()
        row["loss"] = self.fit()
        t2 = time.perf_counter()
        self.wall_s += t2 - t0
        row.update(collect_s=round(t1 - t0, 2), fit_s=round(t2 - t1, 2), wall_s=round(self.wall_s, 1))
        self.history.append(row)
        self.iteration += 1
        return row

    # ------------------------------------------------------------------ checkpoints
    def state(self) -> dict:
        return {"iteration": self.iteration, "wall_s": self.wall_s, "chunks": self.chunks, "history": self.history,
                "total": self.buffer.total}

    def save(self, d: Path) -> None:
        """The trainer's state into ``d`` (optimizer + trainer_state.json; the student is saved by the
        caller as a pretrained dir) and the deletion of chunks no longer in the ring."""
        from lerobot.optim.optimizers import save_optimizer_state

        d.mkdir(parents=True, exist_ok=True)
        save_optimizer_state(self.optimizer, d)
        (d / "trainer_state.json").write_text(json.dumps(self.state()))
        if self.data_dir is not None:
            oldest = self.buffer.total - self.buffer.cap
            for it, (start, size) in enumerate(self.chunks):
                if start + size <= oldest:
                    (self.data_dir / f"{it:06d}.npz").unlink(missing_ok=True)

    def load(self, d: Path) -> None:
        """Continue from a checkpoint written by :meth:`save` (the student's weights loaded by the caller)."""
        from lerobot.optim.optimizers import load_optimizer_state

        st = json.loads((d / "trainer_state.json").read_text())
        self.optimizer = load_optimizer_state(self.optimizer, d)
        self.iteration, self.wall_s = int(st["iteration"]), float(st["wall_s"])
        self.chunks, self.history = [list(c) for c in st["chunks"]], list(st["history"])
        oldest = int(st["total"]) - self.buffer.cap
        for it, (start, size) in enumerate(self.chunks):
            if start + size <= oldest:
                continue
            path = self.data_dir / f"{it:06d}.npz" if self.data_dir is not None else None
            if path is None or not path.exists():
                raise FileNotFoundError(f"resume: the DAgger data of iteration {it} ({path}) is missing; "
                                        "the buffer cannot be rebuilt -- start a new run")
            try:
                with np.load(path, allow_pickle=False) as z:
                    chunk = {k: z[k] for k in ("start", "state", "action", *(f"img_{c}" for c in self.cams))}
            except (OSError, KeyError, EOFError, ValueError, AttributeError, zipfile.BadZipFile) as exc:
                raise ValueError(f"resume: {path} is unreadable ({exc}); start a new run") from None
            if int(chunk["start"]) != start or len(chunk["state"]) != size:
                raise ValueError(f"resume: {path} holds frames {int(chunk['start'])}+{len(chunk['state'])}, "
                                 f"the checkpoint expects {start}+{size}; start a new run")
            self.buffer.put(start, {c: chunk[f"img_{c}"] for c in self.cams}, chunk["state"], chunk["action"])
        self.buffer.total = int(st["total"])


def dagger(env, teacher, student, s: DistillSettings, optimizer, on_iteration=None) -> list[dict]:
    """Run ``s.iterations`` of DAgger in memory (no checkpoints): the loop without the CLI."""
    loop = DAgger(env, teacher, student, s, optimizer)
    for _ in range(s.iterations):
        row = loop.iterate()
        if on_iteration is not None:
            on_iteration(row)
    return loop.history
