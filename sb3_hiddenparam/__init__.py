"""sb3-hiddenparam: unsupervised feature spaces for the hidden parameters of RL systems."""

from sb3_hiddenparam.collect import collect_trajectories
from sb3_hiddenparam.common import NotFittedError
from sb3_hiddenparam.data import TrajectoryDataset
from sb3_hiddenparam.embedding import LatentBisimEmbedder
from sb3_hiddenparam.sb3 import HiddenParamFeaturesExtractor, HiddenParamVecEnv
from sb3_hiddenparam.version import __version__
from sb3_hiddenparam.world_model import TimeInvariantWorldModel

__all__ = [
    "HiddenParamFeaturesExtractor",
    "HiddenParamVecEnv",
    "LatentBisimEmbedder",
    "NotFittedError",
    "TimeInvariantWorldModel",
    "TrajectoryDataset",
    "__version__",
    "collect_trajectories",
]
