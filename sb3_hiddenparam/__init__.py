"""sb3-hiddenparam: unsupervised feature spaces for the hidden parameters of RL systems."""

from sb3_hiddenparam._aliases import install as _install_aliases
from sb3_hiddenparam.common import NotFittedError
from sb3_hiddenparam.data import TrajectoryDataset, collect_trajectories
from sb3_hiddenparam.models import (
    FeatureModels,
    LatentBisimEmbedder,
    MLPWorldModel,
    RecurrentWorldModel,
    TimeInvariantWorldModel,
)
from sb3_hiddenparam.sb3 import (
    HiddenParamFeaturesExtractor,
    HiddenParamVecEnv,
    HiddenParamVecNormalize,
)
from sb3_hiddenparam.version import __version__

_install_aliases()  # the module paths of 0.1 (sb3_hiddenparam.world_model, ...) still import

__all__ = [
    "FeatureModels",
    "HiddenParamFeaturesExtractor",
    "HiddenParamVecEnv",
    "HiddenParamVecNormalize",
    "LatentBisimEmbedder",
    "MLPWorldModel",
    "NotFittedError",
    "RecurrentWorldModel",
    "TimeInvariantWorldModel",
    "TrajectoryDataset",
    "__version__",
    "collect_trajectories",
]
