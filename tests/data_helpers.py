"""Small hand-made TrajectoryDataset inputs shared by the data tests."""

import numpy as np
from gymnasium import spaces

from sb3_hiddenparam import TrajectoryDataset

N, T = 4, 5


def valid_inputs() -> dict:
    """Constructor arguments of a valid dataset: 4 trajectories of up to 5 transitions."""
    rng = np.random.default_rng(0)
    return {
        "observations": rng.normal(size=(N, T + 1, 2)).astype(np.float32),
        "actions": rng.integers(0, 3, size=(N, T)),
        "hidden_params": {"gravity_scale": np.linspace(0.5, 1.5, N)},
        "lengths": np.array([T, 1, 3, T]),
        "action_space": spaces.Discrete(3),
    }


def build(**changes) -> TrajectoryDataset:
    inputs = {**valid_inputs(), **changes}
    return TrajectoryDataset(
        inputs.pop("observations"),
        inputs.pop("actions"),
        inputs.pop("hidden_params"),
        inputs.pop("lengths"),
        **inputs,
    )


def with_value(array: np.ndarray, index: tuple, value) -> np.ndarray:
    array = np.array(array, dtype=np.float64)
    array[index] = value
    return array


def box_actions() -> np.ndarray:
    return np.random.default_rng(1).uniform(-1, 1, size=(N, T, 2)).astype(np.float32)


BOX2 = spaces.Box(-1.0, 1.0, (2,), np.float32)

VALID = valid_inputs()
OBS, ACT = VALID["observations"], VALID["actions"]
