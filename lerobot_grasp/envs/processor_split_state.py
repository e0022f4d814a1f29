"""Env preprocessor step: a joined ``observation.state`` back into state + ``environment_state``.

As ``--robot.type=sim``'s env the object state is appended to ``observation.state`` (a LeRobot
Robot has one state vector, as the ``panda_ros2`` robot does); a policy trained on the split
features (our PPO, the scripted experts) gets them back from this step, which LeRobot runs before
the policy's own processors (``EnvConfig.get_env_processors``).
"""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.configs import FeatureType, PipelineFeatureType, PolicyFeature
from lerobot.processor import ObservationProcessorStep, ProcessorStepRegistry
from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE


@dataclass
@ProcessorStepRegistry.register(name="lerobot_grasp_split_joined_state")
class SplitJoinedStateStep(ObservationProcessorStep):
    #: Length of the robot part (the first components of the joined state).
    state_dim: int = 0

    def observation(self, observation):
        state = observation[OBS_STATE]
        if state.shape[-1] <= self.state_dim:
            raise ValueError(
                f"{OBS_STATE} has {state.shape[-1]} components, expected the {self.state_dim} robot ones "
                "followed by the object state (state_layout=joined)"
            )
        observation = dict(observation)
        observation[OBS_STATE] = state[..., : self.state_dim]
        observation[OBS_ENV_STATE] = state[..., self.state_dim :]
        return observation

    def transform_features(self, features):
        obs = dict(features.get(PipelineFeatureType.OBSERVATION, {}))
        joined = obs.get(OBS_STATE)
        if joined is not None:
            obs[OBS_STATE] = PolicyFeature(type=FeatureType.STATE, shape=(self.state_dim,))
            obs[OBS_ENV_STATE] = PolicyFeature(type=FeatureType.ENV, shape=(joined.shape[0] - self.state_dim,))
        return {**features, PipelineFeatureType.OBSERVATION: obs}
