"""``--policy.type=grasp_ppo``: a Gaussian actor-critic MLP trained with PPO (rsl_rl-style).

Defaults of the PPO fields are the specification's ``PPOCfg``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.optim import AdamWConfig

from lerobot_grasp.policies.common import SingleStepPolicyConfig, identity_normalization
from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE

ACTIVATIONS = ("elu", "relu", "tanh", "silu")


@PreTrainedConfig.register_subclass("grasp_ppo")
@dataclass
class GraspPPOConfig(SingleStepPolicyConfig, PreTrainedConfig):
    # --- networks
    actor_hidden_dims: list[int] = field(default_factory=lambda: [256, 128, 64])
    critic_hidden_dims: list[int] = field(default_factory=lambda: [256, 128, 64])
    activation: str = "elu"
    init_noise_std: float = 1.0
    #: Running mean/variance normalisation of observations, inside the model (exported with it).
    obs_normalization: bool = True
    #: ``select_action`` returns the mean action unless this is set (or ``stochastic=True``).
    stochastic: bool = False
    # --- PPO (the spec's PPOCfg)
    num_learning_epochs: int = 5
    num_mini_batches: int = 4
    learning_rate: float = 3e-4
    gamma: float = 0.99
    lam: float = 0.95
    clip_param: float = 0.2
    value_loss_coef: float = 1.0
    entropy_coef: float = 0.01
    # --- rsl_rl details
    num_steps_per_env: int = 24
    schedule: str = "adaptive"  # adaptive (KL) | fixed
    desired_kl: float = 0.01
    max_grad_norm: float = 1.0
    use_clipped_value_loss: bool = True
    #: Rewards are multiplied by this before GAE: keeps returns (and the value loss) O(10), so
    #: the critic's gradients do not swamp the actor's under the shared gradient-norm clip.
    reward_scale: float = 0.1
    #: Penalty on the action mean leaving [-1, 1] (the env clips there), as rl_games' bounds loss.
    bounds_loss_coef: float = 1.0
    # --- behaviour cloning (forward(), used by lerobot-train)
    bc_lr: float = 1e-3
    normalization_mapping: dict[str, NormalizationMode] = field(default_factory=identity_normalization)
    push_to_hub: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        self.validate_hyperparameters()

    def validate_hyperparameters(self) -> None:
        checks = [
            (self.activation in ACTIVATIONS, f"activation must be one of {ACTIVATIONS}, got {self.activation!r}"),
            (self.schedule in ("adaptive", "fixed"), f"schedule must be 'adaptive' or 'fixed', got {self.schedule!r}"),
            (all(d > 0 for d in self.actor_hidden_dims + self.critic_hidden_dims), "hidden dims must be positive"),
            (self.init_noise_std > 0, f"init_noise_std must be > 0, got {self.init_noise_std}"),
            (self.num_learning_epochs >= 1, f"num_learning_epochs must be >= 1, got {self.num_learning_epochs}"),
            (self.num_mini_batches >= 1, f"num_mini_batches must be >= 1, got {self.num_mini_batches}"),
            (self.learning_rate > 0, f"learning_rate must be > 0, got {self.learning_rate}"),
            (0 < self.gamma <= 1, f"gamma must be in (0, 1], got {self.gamma}"),
            (0 <= self.lam <= 1, f"lam must be in [0, 1], got {self.lam}"),
            (self.clip_param > 0, f"clip_param must be > 0, got {self.clip_param}"),
            (self.num_steps_per_env >= 1, f"num_steps_per_env must be >= 1, got {self.num_steps_per_env}"),
            (self.desired_kl > 0, f"desired_kl must be > 0, got {self.desired_kl}"),
            (self.max_grad_norm > 0, f"max_grad_norm must be > 0, got {self.max_grad_norm}"),
            (self.reward_scale > 0, f"reward_scale must be > 0, got {self.reward_scale}"),
        ]
        for ok, msg in checks:
            if not ok:
                raise ValueError(f"grasp_ppo: {msg}")

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(lr=self.bc_lr, weight_decay=0.0)

    def get_scheduler_preset(self):
        return None

    def validate_features(self) -> None:
        if OBS_STATE not in self.input_features:
            raise ValueError(f"grasp_ppo needs the input feature {OBS_STATE!r}")
        if self.action_feature is None:
            raise ValueError("grasp_ppo needs an output feature 'action'")

    @property
    def observation_keys(self) -> list[str]:
        """Vector observations the actor reads, concatenated in this order."""
        return [k for k in (OBS_STATE, OBS_ENV_STATE) if k in self.input_features]
