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

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.input_features and not self.output_features:
            self.input_features, self.output_features = self.declared_features()

    @classmethod
    def declared_features(cls):
        import importlib

        from lerobot.configs import FeatureType, PolicyFeature
        from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

        from lerobot_grasp.envs.robot import action_dim, robot_state_dim

        module, name = cls.TASK_CLS_PATH.split(":")
        task_cls = getattr(importlib.import_module(module), name)
        inputs = {
            OBS_STATE: PolicyFeature(type=FeatureType.STATE, shape=(robot_state_dim(cls.ACTION_MODE),)),
            OBS_ENV_STATE: PolicyFeature(type=FeatureType.ENV, shape=(task_cls.env_state_dim,)),
        }
        outputs = {ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(action_dim(cls.ACTION_MODE),))}
        return inputs, outputs
