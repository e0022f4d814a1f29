"""Rollouts of any policy on the batched env, written as a LeRobotDataset v3 -- crash-safe.

Episodes are recorded in *rounds*: every env of the batch runs one episode (seed ``seed +
episode_index``, so an episode is reproducible on its own), then the round's episodes are
committed together, as one atomic new version of the dataset (:mod:`lerobot_grasp.datasets.staging`):
the round is written with LeRobot's own writer into a staging copy of the dataset, ``finalize()``d
(parquet footers) and swapped into place.

So a SIGKILL at any moment leaves either the previous or the next complete version: a dataset
that loads, with every committed episode and no partial one.  ``resume=True`` drops the staging
folder and continues from the committed episodes.  The dataset card is
:func:`lerobot_grasp.datasets.cards.write_dataset_card`.
"""

from __future__ import annotations

import json
import logging
import os
import platform
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lerobot_grasp.datasets.cards import write_dataset_card
from lerobot_grasp.datasets.features import (
    DONE,
    INFO,
    QPOS,
    REWARD,
    SUCCESS,
    check_frame,
    dataset_features,
    info_names,
)
from lerobot_grasp.datasets.staging import RootLock, fork, recover, sibling_paths, swap_in, write_json_atomic
from lerobot_grasp.envs.names import ROBOT_TYPE

log = logging.getLogger("lerobot_grasp.record")
os.environ.setdefault("SVT_LOG", "1")  # SVT-AV1 (LeRobot's video encoder): errors only, no banner per video

SIDECAR = "meta/lerobot_grasp.json"
#: Columns this recorder adds to LeRobot's per-episode metadata (``meta/episodes/*.parquet``).
EPISODE_COLUMNS = ("success", "sum_reward", "curriculum_level", "seed")


@dataclass
class RecordSettings:
    repo_id: str
    root: Path
    num_episodes: int
    num_envs: int = 8
    seed: int = 0
    #: Curriculum level per episode, cycled (``episode_index % len``); None: the env config's level.
    levels: list[int] | None = None
    use_videos: bool = True
    resume: bool = False
    image_writer_threads: int = 4
    #: End an episode this long [s] after its first success (None: play it to its time limit; a
    #: demo then idles for the rest of it, which imitation learners copy).
    stop_after_success_s: float | None = None
    #: Free-form provenance written to the sidecar and the dataset card (command, policy, ...).
    provenance: dict = field(default_factory=dict)


class EpisodeBuffer:
    """Frames of the episodes running in the batch, per env."""

    def __init__(self, n: int) -> None:
        self.frames: list[list[dict]] = [[] for _ in range(n)]
        self.done = np.zeros(n, dtype=bool)
        self.sum_reward = np.zeros(n)
        self.success = np.zeros(n, dtype=bool)


def _frame(obs: dict, i: int, action, reward, done, success, info_vec, qpos, task: str) -> dict:
    from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGES, OBS_STATE

    f = {
        OBS_STATE: obs["agent_pos"][i].astype(np.float32),
        ACTION: action[i].astype(np.float32),
        REWARD: np.asarray([reward[i]], dtype=np.float32),
        DONE: np.asarray([done[i]], dtype=bool),
        SUCCESS: np.asarray([success[i]], dtype=bool),
        QPOS: qpos[i].astype(np.float32),
        "task": task,
    }
    if "environment_state" in obs:
        f[OBS_ENV_STATE] = obs["environment_state"][i].astype(np.float32)
    if info_vec is not None:
        f[INFO] = info_vec[i]
    for cam, img in obs.get("pixels", {}).items():
        f[f"{OBS_IMAGES}.{cam}"] = img[i]
    return f


class Recorder:
    """Writes rounds of episodes of ``runner`` (``act(obs, task) -> actions``) on ``env``."""

    def __init__(self, env, runner, settings: RecordSettings, env_cfg=None) -> None:
        self.env, self.runner, self.s, self.env_cfg = env, runner, settings, env_cfg
        self.root = Path(settings.root)
        self.staging = sibling_paths(self.root)[0]
        self.ds = None
        self.features = None
        self.info_keys: list[str] | None = None

    # ------------------------------------------------------------------ dataset versions
    def _open(self, features: dict):
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        from lerobot_grasp.datasets.video import video_backend

        # Videos are encoded as frames are added (no PNG staging: that was 90% of the write time);
        # a full encoder queue blocks, it never drops a frame.
        stream = {"streaming_encoding": True, "encoder_drop_on_full": False} if self.s.use_videos else {}
        if self.root.exists():
            fork(self.root, self.staging)
            ds = LeRobotDataset.resume(self.s.repo_id, root=self.staging, video_backend=video_backend(),
                                       image_writer_threads=self.s.image_writer_threads, **stream)
        else:
            ds = LeRobotDataset.create(self.s.repo_id, fps=int(self.env.metadata["render_fps"]), features=features,
                                       root=self.staging, robot_type=ROBOT_TYPE, use_videos=self.s.use_videos,
                                       image_writer_threads=self.s.image_writer_threads,
                                       video_backend=video_backend(), **stream)
        self._add_episode_columns(ds)
        return ds

    def _add_episode_columns(self, ds) -> None:
        """Adds this recorder's columns to each episode's metadata row (LeRobot keeps extra keys)."""
        meta = ds.meta
        original = meta.save_episode
        pending = self._pending = {}

        def save_episode(episode_index, episode_length, episode_tasks, episode_stats, episode_metadata):
            return original(episode_index, episode_length, episode_tasks, episode_stats,
                            {**episode_metadata, **pending})

        meta.save_episode = save_episode

    def _commit(self, ds, stats: dict) -> None:
        ds.finalize()
        shutil.rmtree(self.staging / "images", ignore_errors=True)
        committed = ds.meta.total_episodes
        sidecar = self.staging / SIDECAR
        side = json.loads(sidecar.read_text()) if sidecar.exists() else {}
        side.update(self._sidecar(committed, stats))
        write_json_atomic(sidecar, side)
        write_dataset_card(self.staging, side, ds.meta)
        swap_in(self.staging, self.root)

    def _sidecar(self, committed: int, stats: dict) -> dict:
        import lerobot
        import mujoco

        import lerobot_grasp

        env_block = {}
        if self.env_cfg is not None:
            import draccus

            env_block = {"type": self.env_cfg.type, **draccus.encode(self.env_cfg)}
        return {
            "format": "lerobot_grasp recording v1",
            "repo_id": self.s.repo_id,
            "env": env_block,
            "gym_id": getattr(self.env_cfg, "gym_id", None),
            "task_description": self.env.task_description,
            "info_names": self.info_keys or [],
            "episode_columns": list(EPISODE_COLUMNS),
            "seed": self.s.seed,
            "levels": self.s.levels,
            "versions": {"lerobot_grasp": lerobot_grasp.__version__, "lerobot": lerobot.__version__,
                         "mujoco": mujoco.__version__, "python": platform.python_version()},
            "provenance": self.s.provenance,
            "committed_episodes": committed,
            "stats": stats,
        }

    # ------------------------------------------------------------------ main loop
    def _level_of(self, episode: int) -> int:
        if self.s.levels:
            return int(self.s.levels[episode % len(self.s.levels)])
        return int(self.env.default_level)

    def run(self, progress: bool = True) -> dict:
        """Record until the dataset holds ``num_episodes``; returns a summary."""
        import datasets
        from tqdm.auto import tqdm

        datasets.disable_progress_bars()  # one bar per saved episode otherwise

        s = self.s
        with RootLock(self.root):
            recover(self.root)
            if self.root.exists() and not s.resume:
                raise FileExistsError(
                    f"dataset root {self.root} already exists; pass --resume=true to add episodes to it, or choose "
                    "a new --dataset.root"
                )
            done_eps = self._committed_episodes()
            self._check_compatible()
            stats = self._load_stats()
            bar = tqdm(total=s.num_episodes, initial=min(done_eps, s.num_episodes), desc="record", unit="ep",
                       disable=not progress, dynamic_ncols=True)
            try:
                while done_eps < s.num_episodes:
                    n_take = min(self.env.num_envs, s.num_episodes - done_eps)
                    rnd = self._rollout(done_eps)
                    self._write_round(rnd, done_eps, n_take, stats)
                    done_eps += n_take
                    bar.update(n_take)
                    bar.set_postfix_str(f"success {stats['successes']}/{stats['episodes']}")
            finally:
                bar.close()
        return {"root": str(self.root), "episodes": done_eps, **stats}

    def _committed_episodes(self) -> int:
        if not self.root.exists():
            return 0
        info = json.loads((self.root / "meta" / "info.json").read_text())
        return int(info["total_episodes"])

    def _load_stats(self) -> dict:
        side = self.root / SIDECAR
        if side.exists():
            return dict(json.loads(side.read_text()).get("stats", {"episodes": 0, "successes": 0}))
        return {"episodes": 0, "successes": 0}

    def _check_compatible(self) -> None:
        """A resumed dataset must have been recorded from the same env spaces."""
        if not self.root.exists():
            return
        info = json.loads((self.root / "meta" / "info.json").read_text())
        side_path = self.root / SIDECAR
        info_keys = json.loads(side_path.read_text()).get("info_names") if side_path.exists() else None
        want = dataset_features(self.env, info_keys or [], self.s.use_videos)
        from lerobot.utils.constants import DEFAULT_FEATURES

        have = {k: v for k, v in info["features"].items() if k not in DEFAULT_FEATURES}
        diff = sorted(k for k in set(want) | set(have)
                      if k not in want or k not in have or tuple(want[k]["shape"]) != tuple(have[k]["shape"])
                      or want[k]["dtype"] != have[k]["dtype"])
        if diff:
            raise ValueError(
                f"cannot resume {self.root}: its features differ from this env's in {diff} (recorded with other "
                "--env options, or with/without cameras); resume with the original options or record to a new root"
            )
        self.info_keys = info_keys

    def _rollout(self, first_episode: int) -> dict:
        env, n = self.env, self.env.num_envs
        seeds = [self.s.seed + first_episode + i for i in range(n)]
        levels = np.array([self._level_of(first_episode + i) for i in range(n)])
        obs, _ = env.reset(seed=seeds, options={"curriculum_level": levels})
        self.runner.reset()
        buf = EpisodeBuffer(n)
        task = env.task_description
        hold = None
        if self.s.stop_after_success_s is not None:
            hold = max(0, int(round(self.s.stop_after_success_s * env.metadata["render_fps"])))
        first_success = np.full(n, -1)
        for step in range(env._max_episode_steps):
            qpos = env.sim.qpos.copy()
            # A camera-only recording (obs_type=pixels) of a scripted expert or state teacher: the
            # runner sees the privileged state, the dataset only what the env observes.
            seen = {**obs, **env.privileged_observation()} if env.obs_type == "pixels" else obs
            action = np.clip(np.asarray(self.runner.act(seen, task), dtype=np.float64).reshape(n, -1), -1.0, 1.0)
            next_obs, reward, term, trunc, info = env.step(action)
            if self.info_keys is None:
                self.info_keys = info_names(info)
            info_vec = (np.stack([np.asarray(info[k], dtype=np.float32) for k in self.info_keys], axis=1)
                        if self.info_keys else None)
            done = term | trunc
            success = np.asarray(info.get("is_success", np.zeros(n, bool)), dtype=bool)
            if hold is not None:
                first_success[(first_success < 0) & success] = step
                done = done | ((first_success >= 0) & (step - first_success >= hold))
            for i in np.flatnonzero(~buf.done):
                buf.frames[i].append(_frame(obs, i, action, reward, done, success, info_vec, qpos, task))
            live = ~buf.done
            buf.sum_reward[live] += reward[live]
            buf.success[live] |= success[live]
            buf.done |= done
            obs = next_obs
            if buf.done.all():
                break
        return {"buffer": buf, "seeds": seeds, "levels": levels}

    def _write_round(self, rnd: dict, first_episode: int, n_take: int, stats: dict) -> None:
        buf = rnd["buffer"]
        features = dataset_features(self.env, self.info_keys or [], self.s.use_videos)
        for i in range(n_take):  # validate the whole round before writing anything
            check_frame(buf.frames[i][0], features)
        ds = self._open(features)
        try:
            for i in range(n_take):
                self._pending.clear()
                self._pending.update({
                    "success": bool(buf.success[i]), "sum_reward": float(buf.sum_reward[i]),
                    "curriculum_level": int(rnd["levels"][i]), "seed": int(rnd["seeds"][i]),
                })
                for f in buf.frames[i]:
                    ds.add_frame(f)
                ds.save_episode(parallel_encoding=False)  # no fork() of a multi-threaded process
            stats["episodes"] = int(stats.get("episodes", 0)) + n_take
            stats["successes"] = int(stats.get("successes", 0)) + int(buf.success[:n_take].sum())
            per_level = stats.setdefault("per_level", {})
            for i in range(n_take):
                row = per_level.setdefault(str(int(rnd["levels"][i])), {"episodes": 0, "successes": 0})
                row["episodes"] += 1
                row["successes"] += int(buf.success[i])
            stats["success_rate"] = stats["successes"] / max(1, stats["episodes"])
            self._commit(ds, stats)
        except BaseException:
            ds.finalize()
            shutil.rmtree(self.staging, ignore_errors=True)
            raise


def load_episode_table(root: Path):
    """Per-episode metadata (LeRobot's columns + :data:`EPISODE_COLUMNS`) as a pandas DataFrame."""
    import pandas as pd

    files = sorted((Path(root) / "meta" / "episodes").rglob("*.parquet"))
    return pd.concat([pd.read_parquet(f) for f in files], ignore_index=True).sort_values("episode_index")


