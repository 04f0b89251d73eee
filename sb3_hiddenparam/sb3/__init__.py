"""The Stable-Baselines3 side: hidden-parameter features for policies while they act.

- :class:`HiddenParamVecEnv`: a ``VecEnvWrapper`` that adds the features (computed online by a
  fitted world model, one batched memory step per vector step) to the observations;
- :class:`HiddenParamFeaturesExtractor`: a ``BaseFeaturesExtractor`` for its Dict observations.
"""

from sb3_hiddenparam.sb3.extractor import (
    ACTIVATIONS,
    FrozenEmbedder,
    FrozenLinear,
    HiddenParamFeaturesExtractor,
)
from sb3_hiddenparam.sb3.layout import FEATURES_KEY, LAYOUTS, OBSERVATION_KEY, FeaturesLayout
from sb3_hiddenparam.sb3.wrapper import FEATURES, HiddenParamVecEnv, check_venv_spaces

__all__ = [
    "ACTIVATIONS",
    "FEATURES",
    "FEATURES_KEY",
    "LAYOUTS",
    "OBSERVATION_KEY",
    "FeaturesLayout",
    "FrozenEmbedder",
    "FrozenLinear",
    "HiddenParamFeaturesExtractor",
    "HiddenParamVecEnv",
    "check_venv_spaces",
]
