"""TrajectoryDataset: construction, indexing, splitting, digests and its own archives."""

import warnings

import numpy as np
import pandas as pd
import pytest
from data_helpers import BOX2, N, T, box_actions, build
from gymnasium import spaces

import gym_hp_envs  # noqa: F401  (registers HP-MountainCar-v0)
from sb3_hiddenparam import TrajectoryDataset
from sb3_hiddenparam.common import space_to_dict
from sb3_hiddenparam.data import check_periods, periodic_difference, wrap_periodic
from sb3_hiddenparam.io import save_archive

ENV_ID = "HP-MountainCar-v0"


def test_valid_inputs_are_normalised():
    data = build()
    assert len(data) == data.n_trajectories == N
    assert (data.horizon, data.obs_dim) == (T, 2)
    assert data.observations.dtype == np.float32
    assert data.actions.dtype == np.int64 and data.actions.shape == (N, T)
    assert data.lengths.dtype == np.int64
    assert list(data.hidden_params.columns) == ["gravity_scale"]
    assert data.hidden_params["gravity_scale"].dtype == np.float64
    assert "gravity_scale" in repr(data)


@pytest.mark.parametrize(
    "actions, action_space, expected",
    [
        (np.zeros((N, T), np.int64) + 2, None, spaces.Discrete(3)),
        (np.zeros((N, T, 1)), spaces.Discrete(3), spaces.Discrete(3)),
        (np.zeros((N, T), np.float32), None, spaces.Box(-np.inf, np.inf, (1,), np.float32)),
        (np.zeros((N, T, 2), np.float32), None, spaces.Box(-np.inf, np.inf, (2,), np.float32)),
    ],
)
def test_default_and_given_action_spaces(actions, action_space, expected):
    data = build(actions=actions, action_space=action_space)
    assert data.action_space == expected
    if isinstance(expected, spaces.Discrete):
        assert data.actions.shape == (N, T)
    else:
        assert data.actions.shape == (N, T, expected.shape[0])
        assert data.actions.dtype == np.float32


def test_hidden_params_are_optional():
    data = build(hidden_params=None)
    assert data.hidden_params.shape == (N, 0)
    assert "none" in repr(data)


def test_transition_mask():
    data = build()
    mask = data.transition_mask
    assert mask.shape == (N, T) and mask.dtype == bool
    np.testing.assert_array_equal(mask.sum(axis=1), data.lengths)
    for i, length in enumerate(data.lengths):
        assert mask[i, :length].all() and not mask[i, length:].any()


def labelled(n: int) -> TrajectoryDataset:
    """``n`` trajectories whose hidden parameter ``id`` is their row number."""
    rng = np.random.default_rng(0)
    return TrajectoryDataset(
        rng.normal(size=(n, 3, 2)),
        rng.integers(0, 2, size=(n, 2)),
        {"id": np.arange(n)},
        rng.integers(1, 3, size=n),
        metadata={"note": "test"},
    )


@pytest.mark.parametrize(
    "index, rows",
    [
        (2, [2]),
        (-1, [9]),
        (slice(1, 4), [1, 2, 3]),
        (np.array([7, 0, 3]), [7, 0, 3]),
        (np.arange(10) % 3 == 0, [0, 3, 6, 9]),
    ],
)
def test_getitem(index, rows):
    data = labelled(10)
    subset = data[index]
    assert isinstance(subset, TrajectoryDataset)
    np.testing.assert_array_equal(subset.hidden_params["id"], rows)
    assert isinstance(subset.hidden_params.index, pd.RangeIndex)
    np.testing.assert_array_equal(subset.observations, data.observations[rows])
    np.testing.assert_array_equal(subset.actions, data.actions[rows])
    np.testing.assert_array_equal(subset.lengths, data.lengths[rows])
    assert subset.action_space == data.action_space
    assert subset.metadata == data.metadata


@pytest.mark.parametrize("fraction", [0.1, 0.25, 0.5, 0.9])
@pytest.mark.parametrize("seed", [0, 1])
def test_split(fraction, seed):
    data = labelled(20)
    first, second = data.split(fraction, seed=seed)
    assert len(second) == max(1, round(fraction * 20)) and len(first) + len(second) == 20
    ids = np.concatenate([first.hidden_params["id"], second.hidden_params["id"]])
    np.testing.assert_array_equal(np.sort(ids), np.arange(20))
    again = data.split(fraction, seed=seed)[1]
    np.testing.assert_array_equal(again.hidden_params["id"], second.hidden_params["id"])


def test_split_depends_on_seed():
    data = labelled(20)
    ids = [tuple(data.split(0.5, seed=seed)[1].hidden_params["id"]) for seed in range(3)]
    assert len(set(ids)) > 1


def test_digest_identifies_the_trajectories():
    data = build()
    assert data.digest() == build().digest() and len(data.digest()) == 64
    relabelled = build(hidden_params={"other": np.zeros(N)}, metadata={"note": 1})
    assert relabelled.digest() == data.digest()  # labels and metadata are not trajectories
    observations = data.observations.copy()
    observations[1, 0, 0] += 1e-3
    assert build(observations=observations).digest() != data.digest()
    assert build(lengths=np.array([T, 2, 3, T])).digest() != data.digest()
    assert data[:3].digest() != data.digest()


def test_observation_names_default_given_and_kept():
    assert build().observation_names == ("x0", "x1")
    data = build(observation_names=["position", "velocity"])  # any sequence: kept as a tuple
    assert data.observation_names == ("position", "velocity")
    assert build(observation_names=np.array(["a", "b"])).observation_names == ("a", "b")
    assert data[1:3].observation_names == data[0].observation_names == data.observation_names
    assert all(part.observation_names == data.observation_names for part in data.split(0.5))
    assert build(observation_names=("b", "a")).digest() == data.digest()  # not trajectories


def test_metadata_is_kept_as_json():
    data = build(metadata={"seed": 3, "prior": {"g": [0.5, 1.0]}, "scale": np.float64(0.5)})
    assert data.metadata == {"seed": 3, "prior": {"g": [0.5, 1.0]}, "scale": 0.5}
    assert build(metadata=None).metadata == {}


# ---------------------------------------------------------------------- files
def box_dataset() -> TrajectoryDataset:
    return build(
        actions=box_actions(),
        action_space=BOX2,
        hidden_params=pd.DataFrame({"a": [1.0, 2.0, 3.0, 4.0], "b": [0.1, 0.2, 0.3, 0.4]}),
        metadata={"env_id": "Synthetic", "nested": {"x": [1, 2]}, "none": None},
        observation_names=("angle", "angular velocity"),
    )


@pytest.fixture(params=["collected", "box"])
def dataset(request, hp_data) -> TrajectoryDataset:
    return hp_data if request.param == "collected" else box_dataset()


def assert_same_dataset(a: TrajectoryDataset, b: TrajectoryDataset) -> None:
    for name in ("observations", "actions", "lengths"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert getattr(a, name).dtype == getattr(b, name).dtype
    pd.testing.assert_frame_equal(a.hidden_params, b.hidden_params)
    assert a.observation_space == b.observation_space
    assert a.action_space == b.action_space
    assert a.metadata == b.metadata
    assert a.observation_names == b.observation_names


def test_save_load_round_trip(dataset, tmp_path):
    path = tmp_path / "data.safetensors"
    dataset.save(path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # e.g. no Box precision warnings on load
        loaded = TrajectoryDataset.load(path)
    assert_same_dataset(dataset, loaded)


def test_collected_metadata_round_trips(hp_data, tmp_path):
    hp_data.save(tmp_path / "data.safetensors")
    loaded = TrajectoryDataset.load(tmp_path / "data.safetensors")
    assert loaded.observation_names == hp_data.observation_names == ("position", "velocity")
    meta = loaded.metadata
    assert meta["env_id"] == ENV_ID
    assert meta["hidden_param_prior"] == {
        "gravity_scale": {"kind": "discrete", "values": [0.75, 1.0, 1.25]}
    }


GOOD_META = {
    "hidden_param_columns": [],
    "observation_space": space_to_dict(spaces.Box(-1.0, 1.0, (2,), np.float32)),
    "action_space": space_to_dict(spaces.Discrete(3)),
    "metadata": {},
}


@pytest.mark.parametrize(
    "changes",
    [
        {"action_space": None},
        {"action_space": {"type": "Tuple"}},
        {"observation_space": {**GOOD_META["observation_space"], "shape": 5}},
        {"hidden_param_columns": 5},
        {"hidden_param_columns": ["missing"]},
        {"metadata": [1]},
        {"observation_names": ["position"]},
        {"observation_names": ["a", "a"]},
        {"observation_names": "ab"},
    ],
)
def test_consistent_but_malformed_archive_gives_value_error(tmp_path, changes):
    """A file with a valid checksum (written by anyone) but bad contents: a ValueError."""
    arrays = {
        "observations": np.zeros((2, 3, 2), np.float32),
        "actions": np.zeros((2, 2), np.int64),
        "lengths": np.array([2, 2]),
    }
    save_archive(tmp_path / "x.safetensors", "TrajectoryDataset", arrays, {**GOOD_META, **changes})
    with pytest.raises(ValueError):
        TrajectoryDataset.load(tmp_path / "x.safetensors")


def test_an_archive_without_observation_names_loads_the_default_names(tmp_path):
    """Files saved before datasets had names (no "observation_names" in their metadata)."""
    assert "observation_names" not in GOOD_META
    arrays = {
        "observations": np.zeros((2, 3, 2), np.float32),
        "actions": np.zeros((2, 2), np.int64),
        "lengths": np.array([2, 2]),
    }
    save_archive(tmp_path / "old.safetensors", "TrajectoryDataset", arrays, GOOD_META)
    assert TrajectoryDataset.load(tmp_path / "old.safetensors").observation_names == ("x0", "x1")


def test_invalid_arrays_in_archive_are_validated(tmp_path):
    arrays = {
        "observations": np.zeros((2, 3, 2), np.float32),
        "actions": np.zeros((2, 2), np.int64),
        "lengths": np.array([2, 5]),
    }
    save_archive(tmp_path / "x.safetensors", "TrajectoryDataset", arrays, GOOD_META)
    with pytest.raises(ValueError, match="lengths"):
        TrajectoryDataset.load(tmp_path / "x.safetensors")


# ---------------------------------------------------------------- periodic entries
def test_observation_periods_come_from_the_metadata():
    np.testing.assert_array_equal(build().observation_periods, [0.0, 0.0])
    data = build(metadata={"observation_periods": [0.0, 2 * np.pi]})
    np.testing.assert_array_equal(data.observation_periods, [0.0, 2 * np.pi])
    with pytest.raises(
        ValueError, match=r"observation_periods.* expected shape \(2,\), got \(3,\)"
    ):
        _ = build(metadata={"observation_periods": [0.0, 1.0, 1.0]}).observation_periods
    with pytest.raises(ValueError, match=r"positive finite period, got -1.0 at 0"):
        _ = build(metadata={"observation_periods": [-1.0, 1.0]}).observation_periods
    with pytest.raises(ValueError, match=r"must be 2 numbers, got"):
        check_periods(["a", "b"], 2)


def test_periodic_difference_takes_the_shorter_way_round():
    periods = np.array([0.0, 2 * np.pi])
    a = np.array([[3.1, 3.1], [0.5, -0.2]])
    b = np.array([[-3.1, -3.1], [0.0, 0.3]])
    diff = periodic_difference(a, b, periods)
    np.testing.assert_allclose(diff, [[6.2, 6.2 - 2 * np.pi], [0.5, -0.5]])
    # it broadcasts, and leaves its inputs alone
    np.testing.assert_allclose(periodic_difference(a, b[0], periods)[1], [3.6, 2.9])
    assert a[0, 1] == 3.1


def test_wrap_periodic_keeps_periodic_entries_in_their_range():
    periods = np.array([0.0, 2 * np.pi])
    x = np.array([[4.0, 4.0], [-7.0, -7.0], [1.0, 1.0]], dtype=np.float32)
    wrapped = wrap_periodic(x, periods)
    assert wrapped.dtype == np.float32
    np.testing.assert_allclose(wrapped[:, 0], x[:, 0])
    np.testing.assert_allclose(wrapped[:, 1], [4.0 - 2 * np.pi, -7.0 + 2 * np.pi, 1.0], rtol=1e-6)
    assert np.all((wrapped[:, 1] >= -np.pi) & (wrapped[:, 1] < np.pi))
    np.testing.assert_array_equal(x[:, 1], [4.0, -7.0, 1.0])  # not in place
