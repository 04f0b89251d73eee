"""A user's SB3 policy file as a collection policy, loaded without running code from the file
(SB3's ``load`` unpickles parts of it; here those parts are given, not read)."""

from __future__ import annotations

import importlib
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces

from sb3_hiddenparam.type_aliases import PathLike

#: Algorithms whose policy files :func:`load_policy_file` reads: name -> module.
ALGORITHMS = {
    "PPO": "stable_baselines3",
    "A2C": "stable_baselines3",
    "SAC": "stable_baselines3",
    "TD3": "stable_baselines3",
    "DDPG": "stable_baselines3",
    "DQN": "stable_baselines3",
    "TQC": "sb3_contrib",
    "TRPO": "sb3_contrib",
    "QRDQN": "sb3_contrib",
    "CrossQ": "sb3_contrib",
}


def _constant(value: float) -> Any:
    return lambda _: value


def load_policy_file(
    path: PathLike,
    observation_space: spaces.Space,
    action_space: spaces.Space,
    *,
    algorithm: str = "PPO",
) -> Any:
    """
    Load an SB3 model file (``model.save(path)``) to act in an env with these spaces. Its
    pickled entries (the spaces, the schedules, the policy class) are not read: the spaces
    are the env's, the schedules constants (the model acts, it does not learn) and the policy
    ``MlpPolicy`` (``MultiInputPolicy`` for Dict observations); the weights are read with
    ``weights_only=True``. A file whose ``policy_kwargs`` are pickled (e.g. a custom features
    extractor) is refused: building its policy would need them.

    :param path: the ``.zip`` file
    :param observation_space: the env's observation space
    :param action_space: the env's action space
    :param algorithm: the algorithm that saved it (a key of :data:`ALGORITHMS`)
    :return: the model (its ``predict`` acts)
    :raises ValueError: for a file that is not an SB3 model, an unknown algorithm, pickled
        ``policy_kwargs`` or weights that do not fit the spaces
    """
    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm must be one of {sorted(ALGORITHMS)}, got {algorithm!r}")
    file = Path(path)
    try:
        with zipfile.ZipFile(file) as archive:
            data = json.loads(archive.read("data"))
    except (OSError, KeyError, zipfile.BadZipFile, json.JSONDecodeError) as error:
        raise ValueError(f"{path} is not an SB3 model file (model.save(path)): {error}") from None
    pickled = {
        key for key, item in data.items() if isinstance(item, dict) and ":serialized:" in item
    }
    if "policy_kwargs" in pickled:
        raise ValueError(
            f"{path} keeps its policy_kwargs pickled ({data['policy_kwargs'].get(':type:')}), "
            "and loading them would run code from the file: collect with a policy whose "
            "policy_kwargs are plain values (net_arch, ...), or pass the loaded model to "
            "collect_trajectories(policy=model) yourself"
        )
    algorithm_class = getattr(importlib.import_module(ALGORITHMS[algorithm]), algorithm)
    alias = "MultiInputPolicy" if isinstance(observation_space, spaces.Dict) else "MlpPolicy"
    given: dict[str, Any] = dict.fromkeys(pickled)
    given.update(
        policy_class=algorithm_class.policy_aliases[alias],
        observation_space=observation_space,
        action_space=action_space,
        lr_schedule=_constant(0.0),
        learning_rate=0.0,
    )
    for key in ("clip_range", "clip_range_vf", "exploration_schedule"):
        if key in pickled:
            given[key] = _constant(0.0)
    try:
        return algorithm_class.load(file, custom_objects=given, device="cpu")
    except (RuntimeError, KeyError, ValueError, TypeError, AttributeError) as error:
        raise ValueError(
            f"{path} does not hold a {algorithm} policy for observations {observation_space} "
            f"and actions {action_space}: {error}"
        ) from None


class FilePolicy:
    """
    A collection policy that samples an SB3 model's stochastic actions, seeded from the
    collection's random generator (the same seed, the same actions; torch's global random
    state is left as it was).

    :param model: an SB3 model (``predict``)
    :param description: what it is, for the data's metadata (e.g. the file)
    """

    def __init__(self, model: Any, description: str) -> None:
        self.model = model
        #: The data's ``metadata["policy"]``.
        self.description = description

    def __call__(self, observations: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        with th.random.fork_rng(devices=[]):
            th.manual_seed(int(rng.integers(2**62)))
            actions, _ = self.model.predict(observations, deterministic=False)
        return np.asarray(actions)
