"""Success-gated curriculum (the spec's ``GraspCurriculum``), shared by every task and the trainer.

The env only applies a level per env at reset; this object decides the level from measured
success: promote when the success rate of episodes finished at the current level exceeds
``success_threshold`` (0.7 in the spec), measured over at least ``min_episodes`` episodes.
A fraction ``replay_fraction`` of envs replays a uniformly drawn lower level, so earlier skills
are not forgotten.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class CurriculumConfig:
    enabled: bool = True
    start_level: int = 0
    success_threshold: float = 0.7
    min_episodes: int = 256
    replay_fraction: float = 0.2

    def validate(self, num_levels: int) -> None:
        if not 0 <= self.start_level < num_levels:
            raise ValueError(f"curriculum.start_level must be in [0, {num_levels - 1}], got {self.start_level}")
        if not 0.0 < self.success_threshold <= 1.0:
            raise ValueError(f"curriculum.success_threshold must be in (0, 1], got {self.success_threshold}")
        if not 0.0 <= self.replay_fraction < 1.0:
            raise ValueError(f"curriculum.replay_fraction must be in [0, 1), got {self.replay_fraction}")
        if self.min_episodes < 1:
            raise ValueError(f"curriculum.min_episodes must be >= 1, got {self.min_episodes}")


class SuccessCurriculum:
    """Level state + promotion rule.  ``state_dict`` / ``load_state_dict`` for exact resume."""

    def __init__(self, cfg: CurriculumConfig, num_levels: int) -> None:
        cfg.validate(num_levels)
        self.cfg = cfg
        self.num_levels = num_levels
        self.level = cfg.start_level if cfg.enabled else num_levels - 1
        self.successes = 0
        self.episodes = 0

    def record(self, levels: np.ndarray, successes: np.ndarray) -> None:
        """Count finished episodes (their level and success); only the current level counts."""
        at = np.asarray(levels) == self.level
        self.episodes += int(at.sum())
        self.successes += int(np.asarray(successes)[at].sum())

    def success_rate(self) -> float:
        return self.successes / self.episodes if self.episodes else 0.0

    def update(self) -> bool:
        """Promote if the measured success rate is above the threshold; returns True on promotion."""
        if not self.cfg.enabled or self.episodes < self.cfg.min_episodes:
            return False
        promoted = self.success_rate() > self.cfg.success_threshold and self.level < self.num_levels - 1
        if promoted:
            self.level += 1
        self.successes = self.episodes = 0
        return promoted

    def sample_levels(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Levels for ``n`` envs' next episodes."""
        levels = np.full(n, self.level, dtype=np.int64)
        if self.level > 0 and self.cfg.replay_fraction > 0:
            replay = rng.random(n) < self.cfg.replay_fraction
            levels[replay] = rng.integers(0, self.level, size=int(replay.sum()))
        return levels

    def state_dict(self) -> dict:
        return {"level": self.level, "successes": self.successes, "episodes": self.episodes}

    def load_state_dict(self, state: dict) -> None:
        self.level, self.successes, self.episodes = int(state["level"]), int(state["successes"]), int(state["episodes"])
