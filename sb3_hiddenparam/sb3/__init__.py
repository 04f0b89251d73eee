"""The Stable-Baselines3 side: hidden-parameter features for policies while they act.

- :class:`HiddenParamVecEnv`: a ``VecEnvWrapper`` that adds the features (computed online by a
  fitted world model, one batched memory step per vector step) to the observations;
- :class:`HiddenParamFeaturesExtractor`: a ``BaseFeaturesExtractor`` for its Dict observations;
- :class:`HiddenParamVecNormalize`: SB3's ``VecNormalize`` around it that leaves the features at
  their own scale, in either layout (the flat one needs no Dict observations);
- a supervised baseline, RMA-style adaptation (:mod:`sb3_hiddenparam.sb3.adaptation`):
  :class:`PrivilegedParamsVecEnv` and :class:`RMAFeaturesExtractor` (phase 1),
  :class:`AdaptationModule` and :class:`AdaptationTrainer` (phase 2), :class:`AdaptationVecEnv`
  (deployment).
"""

from sb3_hiddenparam.sb3.adaptation import (
    LATENT_GIVEN_KEY,
    LATENT_KEY,
    MODULE_KINDS,
    PARAMS_KEY,
    AdaptationModule,
    AdaptationTrainer,
    AdaptationVecEnv,
    PrivilegedParamsVecEnv,
    RMAFeaturesExtractor,
)
from sb3_hiddenparam.sb3.extractor import (
    ACTIVATIONS,
    FrozenEmbedder,
    FrozenLinear,
    HiddenParamFeaturesExtractor,
)
from sb3_hiddenparam.sb3.layout import FEATURES_KEY, LAYOUTS, OBSERVATION_KEY, FeaturesLayout
from sb3_hiddenparam.sb3.normalize import HiddenParamVecNormalize, features_layout_of
from sb3_hiddenparam.sb3.wrapper import FEATURES, HiddenParamVecEnv, check_venv_spaces

__all__ = [
    "ACTIVATIONS",
    "FEATURES",
    "FEATURES_KEY",
    "LATENT_GIVEN_KEY",
    "LATENT_KEY",
    "LAYOUTS",
    "MODULE_KINDS",
    "OBSERVATION_KEY",
    "PARAMS_KEY",
    "AdaptationModule",
    "AdaptationTrainer",
    "AdaptationVecEnv",
    "FeaturesLayout",
    "FrozenEmbedder",
    "FrozenLinear",
    "HiddenParamFeaturesExtractor",
    "HiddenParamVecEnv",
    "HiddenParamVecNormalize",
    "PrivilegedParamsVecEnv",
    "RMAFeaturesExtractor",
    "check_venv_spaces",
    "features_layout_of",
]
