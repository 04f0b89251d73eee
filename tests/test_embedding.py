import warnings

import numpy as np
import pandas as pd
import pytest
import torch as th

from sb3_hiddenparam import LatentBisimEmbedder, TimeInvariantWorldModel
from sb3_hiddenparam.io import load_archive, save_archive


@pytest.fixture(scope="module")
def split_embedder(hp_data, wm_kwargs, embedder_kwargs) -> LatentBisimEmbedder:
    """An embedder on a world model whose memory is split 3 (time-invariant) + 5 (regular)."""
    model = TimeInvariantWorldModel(
        hp_data.observation_space, hp_data.action_space, **{**wm_kwargs, "invariant_size": 3}
    ).fit(hp_data)
    return LatentBisimEmbedder(model, **embedder_kwargs).fit(hp_data)


@pytest.fixture(params=["full", "split"])
def any_embedder(request, embedder, split_embedder) -> LatentBisimEmbedder:
    return embedder if request.param == "full" else split_embedder


def memories(embedder: LatentBisimEmbedder, data, n: int, seed: int = 0) -> np.ndarray:
    """``n`` memories (n, hidden_size) of the embedder's world model, picked at random."""
    memory = embedder.world_model.memory(data).reshape(-1, embedder.world_model.hidden_size)
    return memory[np.random.default_rng(seed).choice(len(memory), n, replace=False)]


def naive_distances(embedder: LatentBisimEmbedder, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """d(h_i, h_j) = mean over the stored pairs of the L1 change of the decoder's output."""
    net = embedder.world_model.network
    k = embedder.world_model.invariant_size
    obs, act, regular = embedder.pair_obs_, embedder.pair_act_, embedder.pair_regular_memory_
    n_pairs = obs.shape[0]

    def predictions(memory: np.ndarray) -> th.Tensor:
        invariant = th.as_tensor(memory[:k], dtype=th.float32)[None].expand(n_pairs, -1)
        return net.decode(obs, act, th.cat([invariant, regular], dim=-1))

    out = np.empty((len(a), len(b)))
    with th.no_grad():
        for i, h_i in enumerate(a):
            for j, h_j in enumerate(b):
                diff = predictions(h_i) - predictions(h_j)
                out[i, j] = diff.abs().sum(dim=-1).mean().item()
    return out


# ---------------------------------------------------------------------- fit
def test_fit_returns_self(ti_model, hp_data, embedder_kwargs):
    embedder = LatentBisimEmbedder(ti_model, **embedder_kwargs)
    assert embedder.distance_scale_ is None and embedder.history_ is None
    assert embedder.fit(hp_data) is embedder
    assert embedder.distance_scale_ > 0
    assert list(embedder.history_.columns) == ["step", "loss"]
    assert embedder.pair_obs_.shape == (16, 2)
    assert embedder.pair_act_.shape == (16, 3)  # one-hot Discrete(3)
    assert embedder.pair_regular_memory_.shape == (16, 0)


def test_training_loss_decreases(embedder, split_embedder):
    for fitted in (embedder, split_embedder):
        loss = fitted.history_["loss"].to_numpy()
        assert fitted.history_["step"].iloc[-1] == 20
        assert loss[-1] < 0.7 * loss[0]


def test_seeded_fit_is_reproducible(ti_model, hp_data, embedder_kwargs, embedder):
    again = LatentBisimEmbedder(ti_model, **embedder_kwargs).fit(hp_data)
    other = LatentBisimEmbedder(ti_model, **{**embedder_kwargs, "seed": 1}).fit(hp_data)
    memory = ti_model.memory(hp_data)
    np.testing.assert_array_equal(again.transform(memory), embedder.transform(memory))
    assert not np.array_equal(other.transform(memory), embedder.transform(memory))


# ---------------------------------------------------------------------- transform
@pytest.mark.parametrize("lead", [(), (1,), (5,), (3, 4), (2, 3, 4)])
def test_transform_any_leading_shape(any_embedder, lead):
    memory = np.random.default_rng(0).normal(size=(*lead, 8)).astype(np.float32)
    z = any_embedder.transform(memory)
    assert z.shape == (*lead, 4) and z.dtype == np.float32
    flat = any_embedder.transform(memory.reshape(-1, 8))
    np.testing.assert_allclose(z.reshape(-1, 4), flat, rtol=1e-6, atol=1e-7)


def test_transform_world_model_memories(any_embedder, hp_data):
    memory = any_embedder.world_model.memory(hp_data)
    z = any_embedder.transform(memory)
    assert z.shape == (len(hp_data), hp_data.horizon + 1, 4)
    assert np.isfinite(z).all()
    # the zero initial memory has one embedding
    np.testing.assert_allclose(z[:, 0], np.broadcast_to(z[0, 0], z[:, 0].shape), atol=1e-6)
    assert any_embedder.transform(np.zeros((0, 8))).shape == (0, 4)


def test_split_embedding_ignores_the_regular_memory(split_embedder):
    memory = np.random.default_rng(0).normal(size=(6, 8)).astype(np.float32)
    other = memory.copy()
    other[:, 3:] = np.random.default_rng(1).normal(size=(6, 5))
    np.testing.assert_array_equal(split_embedder.transform(other), split_embedder.transform(memory))
    distances = split_embedder.pairwise_distances(memory, other)
    np.testing.assert_allclose(np.diag(distances), 0.0, atol=1e-6)


# ---------------------------------------------------------------------- distances
def test_pairwise_distances_properties(any_embedder, hp_data):
    a = memories(any_embedder, hp_data, 6)
    b = memories(any_embedder, hp_data, 4, seed=1)
    assert any_embedder.pairwise_distances(a, b).shape == (6, 4)
    d = any_embedder.pairwise_distances(a, a)
    assert d.shape == (6, 6) and d.dtype == np.float32
    np.testing.assert_allclose(d, d.T, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.diag(d), 0.0, atol=1e-6)
    assert (d >= 0).all()
    assert d[~np.eye(6, dtype=bool)].min() > 0  # different memories, different predictions


def test_pairwise_distances_match_naive_reference(any_embedder, hp_data):
    a = memories(any_embedder, hp_data, 4)
    b = memories(any_embedder, hp_data, 3, seed=1)
    np.testing.assert_allclose(
        any_embedder.pairwise_distances(a, b),
        naive_distances(any_embedder, a, b),
        rtol=1e-4,
        atol=1e-6,
    )


def test_pairwise_distances_with_small_chunks(ti_model, hp_data, embedder_kwargs, embedder):
    chunked = LatentBisimEmbedder(ti_model, **{**embedder_kwargs, "chunk_size": 3}).fit(hp_data)
    a = memories(embedder, hp_data, 7)
    np.testing.assert_allclose(
        chunked.pairwise_distances(a, a), embedder.pairwise_distances(a, a), rtol=1e-5, atol=1e-6
    )


def test_embedding_distances_follow_the_distance(embedder, hp_data):
    """The L1 distance of embeddings is trained to match d: at least they are correlated."""
    a = memories(embedder, hp_data, 40)
    d = embedder.pairwise_distances(a, a)
    z = embedder.transform(a)
    e = np.abs(z[:, None] - z[None]).sum(-1)
    upper = np.triu_indices(len(a), 1)
    assert np.corrcoef(d[upper], e[upper])[0, 1] > 0.5


# ---------------------------------------------------------------------- files
def test_save_load_round_trip(any_embedder, hp_data, tmp_path):
    path = tmp_path / "embedder.safetensors"
    any_embedder.save(path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        loaded = LatentBisimEmbedder.load(path, any_embedder.world_model)
    assert loaded.get_params() == any_embedder.get_params()
    assert loaded.distance_scale_ == any_embedder.distance_scale_
    pd.testing.assert_frame_equal(loaded.history_, any_embedder.history_)
    for name in ("pair_obs_", "pair_act_", "pair_regular_memory_"):
        assert th.equal(getattr(loaded, name), getattr(any_embedder, name))
    memory = any_embedder.world_model.memory(hp_data)
    np.testing.assert_array_equal(loaded.transform(memory), any_embedder.transform(memory))
    a = memory[:, -1]
    np.testing.assert_array_equal(
        loaded.pairwise_distances(a, a), any_embedder.pairwise_distances(a, a)
    )


def test_load_with_the_saved_world_model(embedder, ti_model, hp_data, tmp_path):
    ti_model.save(tmp_path / "model.safetensors")
    embedder.save(tmp_path / "embedder.safetensors")
    model = TimeInvariantWorldModel.load(tmp_path / "model.safetensors")
    loaded = LatentBisimEmbedder.load(tmp_path / "embedder.safetensors", model)
    memory = model.memory(hp_data)
    np.testing.assert_array_equal(loaded.transform(memory), embedder.transform(memory))


def test_load_with_another_world_model(embedder, baseline_model, split_embedder, tmp_path):
    path = tmp_path / "embedder.safetensors"
    embedder.save(path)
    for other in (baseline_model, split_embedder.world_model):
        with pytest.raises(ValueError, match="different world model"):
            LatentBisimEmbedder.load(path, other)


def test_archives_with_the_old_parameter_name_load(embedder, hp_data, tmp_path):
    """Archives of 0.1 stored ``n_pairs``; they load as ``n_state_action_pairs``."""
    path = tmp_path / "embedder.safetensors"
    embedder.save(path)
    arrays, metadata = load_archive(path, "LatentBisimEmbedder")
    params = metadata["params"]
    params["n_pairs"] = params.pop("n_state_action_pairs")
    save_archive(path, "LatentBisimEmbedder", arrays, metadata)
    loaded = LatentBisimEmbedder.load(path, embedder.world_model)
    assert loaded.n_state_action_pairs == embedder.n_state_action_pairs == 16
    memory = embedder.world_model.memory(hp_data)
    np.testing.assert_array_equal(loaded.transform(memory), embedder.transform(memory))
