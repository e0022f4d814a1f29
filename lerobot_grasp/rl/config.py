"""The PPO runner's settings: the training loop (length, budget, evaluation cadence, checkpoints,
logging), the curriculum and the auxiliary behaviour cloning.

``lerobot-grasp-train``'s ``TrainPPOConfig`` extends it with what the runner does not read (env,
policy, output dir, resume, threads, distributed backend), so these fields are top-level flags
(``--eval_freq``, ``--bc_coef``, ...). The PPO loss knobs are the policy's
(``GraspPPOConfig``: saved in every checkpoint's ``config.json``); ``bc_coef`` and
``bc_decay_iterations`` go to ``PPO`` beside them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot_grasp.envs.curriculum import CurriculumConfig


@dataclass
class RunnerConfig:
    num_envs: int = 2048
    max_iterations: int = 5000
    #: Wall-clock budget in minutes (stops after the iteration that crosses it); None = no limit.
    max_minutes: float | None = None
    seed: int = 1
    save_freq: int = 50  # iterations between checkpoints
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    #: Deterministic evaluation at the last curriculum level every ``eval_freq`` iterations
    #: (0: never) on ``eval_episodes`` held-out episodes; training stops once it reaches
    #: ``target_success`` (None: never stop early).
    eval_freq: int = 10
    eval_episodes: int = 100
    target_success: float | None = None
    progress_bar: bool = True
    log_freq: int = 10  # iterations between log lines
    #: Auxiliary behaviour cloning (DAgger-style): a scripted expert (``stack_expert``) labels
    #: every state of the rollouts and PPO's loss adds ``bc_coef * |mean action - expert|^2``,
    #: decayed linearly to 0 over ``bc_decay_iterations`` (0: constant).  Off by default
    #: (``expert: null``); configs/stack_blocks_ppo.yaml turns it on.
    expert: str | None = None
    bc_coef: float = 0.0
    bc_decay_iterations: int = 0

    def validate(self) -> None:
        checks = [
            (self.num_envs >= 1, f"num_envs must be >= 1, got {self.num_envs}"),
            (self.max_iterations >= 1, f"max_iterations must be >= 1, got {self.max_iterations}"),
            (self.max_minutes is None or self.max_minutes > 0, f"max_minutes must be > 0, got {self.max_minutes}"),
            (self.save_freq >= 1, f"save_freq must be >= 1, got {self.save_freq}"),
            (self.eval_freq >= 0, f"eval_freq must be >= 0, got {self.eval_freq}"),
            (self.target_success is None or 0 < self.target_success <= 1, "target_success must be in (0, 1]"),
            (self.log_freq >= 1, f"log_freq must be >= 1, got {self.log_freq}"),
            (self.bc_coef >= 0, f"bc_coef must be >= 0, got {self.bc_coef}"),
            (self.bc_decay_iterations >= 0, f"bc_decay_iterations must be >= 0, got {self.bc_decay_iterations}"),
            (self.expert is None or self.bc_coef > 0, "expert is set but bc_coef is 0: set bc_coef > 0 (or expert: null)"),
        ]
        for ok, msg in checks:
            if not ok:
                raise ValueError(msg)
