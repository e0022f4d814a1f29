"""Pieces shared by lerobot_grasp's policy configs."""

from __future__ import annotations

from lerobot.configs import NormalizationMode


def identity_normalization() -> dict[str, NormalizationMode]:
    """Normalisation mapping for policies that normalise inside the model (or need none)."""
    return {k: NormalizationMode.IDENTITY for k in ("VISUAL", "STATE", "ENV", "ACTION")}


class SingleStepPolicyConfig:
    """Mixin: a policy that reads the current observation and emits one action (no deltas)."""

    @property
    def observation_delta_indices(self):
        return None

    @property
    def action_delta_indices(self):
        return None

    @property
    def reward_delta_indices(self):
        return None


class ScriptedExpertConfigMixin:
    """Mixin for weightless expert configs: they declare the features of the one env layout they drive.

    LeRobot 0.7's ``lerobot-eval`` checks a policy's declared features against the simulator before
    building it, so an expert named by ``--policy.type`` must declare them itself.  The env config
    reads ``ACTION_MODE`` (via the policy type on the command line) to step in the expert's mode.
    """

    ACTION_MODE = "joint_pos"
    TASK_CLS_PATH = "lerobot_grasp.envs.tasks.grasp_cube:GraspCubeTask"
    #: The ``--env.type`` the expert drives (named in its errors).
    ENV_TYPE = "grasp_cube"

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.input_features and not self.output_features:
            self.input_features, self.output_features = self.declared_features()

    @classmethod
    def task_cls(cls):
        import importlib

        module, name = cls.TASK_CLS_PATH.split(":")
        return getattr(importlib.import_module(module), name)

    @classmethod
    def declared_features(cls):
        from lerobot.configs import FeatureType, PolicyFeature
        from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

        from lerobot_grasp.envs.robot import action_dim, robot_state_dim

        task_cls = cls.task_cls()
        inputs = {
            OBS_STATE: PolicyFeature(type=FeatureType.STATE, shape=(robot_state_dim(cls.ACTION_MODE),)),
            OBS_ENV_STATE: PolicyFeature(type=FeatureType.ENV, shape=(task_cls.env_state_dim,)),
        }
        outputs = {ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(action_dim(cls.ACTION_MODE),))}
        return inputs, outputs

    def get_optimizer_preset(self):
        from lerobot.optim import AdamWConfig

        return AdamWConfig(lr=1e-4)  # never used: the expert has no weights

    def get_scheduler_preset(self):
        return None

    def validate_features(self) -> None:
        """The env must give the expert the observation and action layout it was written for."""
        from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE

        from lerobot_grasp.envs.robot import action_dim

        missing = [k for k in (OBS_STATE, OBS_ENV_STATE) if k not in self.input_features]
        if missing:
            raise ValueError(
                f"{self.type} needs input features {missing}; use an env that provides "
                f"'agent_pos' and 'environment_state' (--env.type={self.ENV_TYPE})"
            )
        env_dim, want_env = self.input_features[OBS_ENV_STATE].shape, (self.task_cls().env_state_dim,)
        if tuple(env_dim) != want_env:
            raise ValueError(
                f"{self.type} reads {want_env[0]}-D environment_state of --env.type={self.ENV_TYPE}, "
                f"got {tuple(env_dim)}; use --env.type={self.ENV_TYPE}"
            )
        want = (action_dim(self.ACTION_MODE),)
        if self.action_feature is None or tuple(self.action_feature.shape) != want:
            shape = None if self.action_feature is None else self.action_feature.shape
            raise ValueError(
                f"{self.type} emits {want[0]}-D {self.ACTION_MODE} actions; the env's action feature is {shape} "
                f"(use --env.action_mode={self.ACTION_MODE})"
            )
