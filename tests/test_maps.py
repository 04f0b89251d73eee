"""The maps of the feature spaces: known answers on synthetic features, seeds, the figure,
bad inputs, a smoke run on tiny models and (slow) the paper-scale mountain-car models."""

import importlib.util
import os
import sys
import types
from pathlib import Path
from typing import ClassVar

import numpy as np
import pandas as pd
import pytest
from matplotlib import image
from sklearn.manifold import trustworthiness
from sklearn.model_selection import LeaveOneOut, cross_val_predict
from sklearn.neighbors import KNeighborsClassifier, KNeighborsRegressor
from threadpoolctl import threadpool_info

from sb3_hiddenparam import FeatureModels, collect_trajectories
from sb3_hiddenparam.analysis import (
    FEATURE_SETS,
    feature_maps,
    maps_for_models,
    plot_feature_maps,
)
from sb3_hiddenparam.analysis.maps import COORD_COLUMNS, SCORE_COLUMNS
from sb3_hiddenparam.pipeline import RunFolder

#: Not imported here: feature_maps imports it (numba changes OpenMP thread counts on import).
HAVE_UMAP = importlib.util.find_spec("umap") is not None
needs_umap = pytest.mark.skipif(not HAVE_UMAP, reason="umap-learn is not installed")
ROOT = Path(__file__).resolve().parents[1]
ENV_ID = "HP-MountainCar-v0"
CLASSES = np.array([0.75, 1.0, 1.25])
N = 30
STEPS = (1, 2, 3)


def discrete_values(n: int = N) -> np.ndarray:
    return np.resize(CLASSES, n)


def clustered(values: np.ndarray, steps: int = 4, dim: int = 5, seed: int = 0) -> np.ndarray:
    """Features (N, steps, dim): one tight cluster per value, far apart."""
    rng = np.random.default_rng(seed)
    centres = {v: 20.0 * rng.normal(size=dim) for v in sorted(set(values))}
    base = np.stack([centres[v] for v in values])[:, None, :]
    return base + rng.normal(size=(len(values), steps, dim))


def noise(n: int = N, steps: int = 4, dim: int = 5, seed: int = 1) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(n, steps, dim))


def map_scores(scores: pd.DataFrame, name: str, space: str = "map") -> pd.Series:
    chosen = scores[(scores["score_name"] == name) & (scores["space"] == space)]
    return chosen.set_index(["features", "step"])["score"]


# ---------------------------------------------------------------------- known answers
def test_frames_are_tidy():
    values = discrete_values()
    coords, scores = feature_maps(
        {"a": clustered(values), "b": noise()}, values, kind="classification", steps=STEPS
    )
    assert tuple(coords.columns) == COORD_COLUMNS
    assert tuple(scores.columns) == SCORE_COLUMNS
    assert len(coords) == 2 * len(STEPS) * N
    assert list(dict.fromkeys(coords["features"])) == ["a", "b"]
    panel = coords[(coords["features"] == "b") & (coords["step"] == 2)]
    np.testing.assert_array_equal(panel["trajectory"], np.arange(N))
    np.testing.assert_array_equal(panel["value"], values)
    assert np.isfinite(coords[["x", "y"]].to_numpy()).all()
    # per panel: silhouette and kNN accuracy on the map and on the features, trustworthiness
    assert len(scores) == 2 * len(STEPS) * 5
    assert set(scores["method"]) == {"tsne"}
    assert set(zip(scores["space"], scores["score_name"], strict=True)) == {
        ("map", "silhouette"),
        ("map", "knn_accuracy"),
        ("features", "silhouette"),
        ("features", "knn_accuracy"),
        ("map", "trustworthiness"),
    }


def test_panels_drawn_in_threads_are_the_serial_ones():
    values = discrete_values()
    features = {"a": clustered(values), "b": noise()}
    serial = feature_maps(features, values, kind="classification", steps=STEPS)
    threaded = feature_maps(features, values, kind="classification", steps=STEPS, n_jobs=3)
    for one, other in zip(serial, threaded, strict=True):
        pd.testing.assert_frame_equal(one, other)
    with pytest.raises(ValueError, match="n_jobs must be"):
        feature_maps(features, values, kind="classification", steps=STEPS, n_jobs=0)


def test_separated_clusters_against_shuffled_labels():
    values = discrete_values(60)  # 20 a cluster: t-SNE keeps clusters above its perplexity whole
    features = {"clusters": clustered(values)}
    _, scores = feature_maps(features, values, kind="classification", steps=STEPS)
    shuffled = np.random.default_rng(0).permutation(values)
    _, mixed = feature_maps(features, shuffled, kind="classification", steps=STEPS)
    assert (map_scores(scores, "silhouette") > 0.9).all()
    assert (map_scores(scores, "silhouette", "features") > 0.9).all()
    assert (map_scores(scores, "trustworthiness") > 0.9).all()
    assert (map_scores(scores, "knn_accuracy") == 1.0).all()
    assert (map_scores(mixed, "silhouette").abs() < 0.15).all()
    assert (map_scores(mixed, "knn_accuracy") < 0.6).all()  # chance: 1/3


def test_regression_error_low_for_informative_features():
    rng = np.random.default_rng(0)
    values = rng.uniform(0.5, 2.0, N)
    informative = values[:, None, None] * np.ones((1, 4, 3)) + 0.01 * rng.normal(size=(N, 4, 3))
    task = {"kind": "regression", "low": 0.5, "high": 2.0}
    _, scores = feature_maps(
        {"informative": informative, "noise": noise()}, values, kind=task, steps=STEPS
    )
    assert set(scores["score_name"]) == {"knn_nmae", "trustworthiness"}
    error = map_scores(scores, "knn_nmae")
    assert (error["informative"] < 0.05).all()
    assert (error["noise"] > 0.15).all()
    # the observed range (here narrower than the prior's) gives a larger normalised error
    _, observed = feature_maps({"noise": noise()}, values, kind="regression", steps=STEPS)
    ratio = map_scores(observed, "knn_nmae") / error["noise"]
    np.testing.assert_allclose(ratio, 1.5 / np.ptp(values))


def test_feature_space_scores_are_leave_one_out_and_use_the_probe_metric():
    rng = np.random.default_rng(3)
    values = rng.uniform(0.0, 1.0, N)
    features = rng.normal(size=(N, 2, 3)) + values[:, None, None]
    name = "Time-Invariant + Embedding"  # mapped and scored with the L1 distance
    coords, scores = feature_maps(
        {name: features}, values, kind="regression", steps=(1,), standardize="none"
    )
    expected = cross_val_predict(
        KNeighborsRegressor(n_neighbors=5, metric="manhattan"),
        features[:, 1],
        values,
        cv=LeaveOneOut(),
    )
    error = np.abs(expected - values).mean() / np.ptp(values)
    assert map_scores(scores, "knn_nmae", "features").iloc[0] == pytest.approx(error)
    mapped = coords[["x", "y"]].to_numpy()
    trust = trustworthiness(features[:, 1], mapped, n_neighbors=5, metric="manhattan")
    assert map_scores(scores, "trustworthiness").iloc[0] == pytest.approx(trust)


def test_knn_accuracy_is_leave_one_out():
    rng = np.random.default_rng(4)
    values = discrete_values()
    features = rng.normal(size=(N, 2, 3)) + 0.5 * (values[:, None, None] - 1) * 8
    _, scores = feature_maps(
        {"a": features}, values, kind="classification", steps=(1,), standardize="none"
    )
    codes = np.searchsorted(CLASSES, values)
    expected = cross_val_predict(
        KNeighborsClassifier(n_neighbors=5), features[:, 1], codes, cv=LeaveOneOut()
    )
    accuracy = map_scores(scores, "knn_accuracy", "features").iloc[0]
    assert accuracy == pytest.approx(np.mean(expected == codes))
    assert 0.4 < accuracy < 1.0  # neither trivial nor chance


def test_global_standardisation_ignores_the_scale():
    values = discrete_values()
    features = clustered(values)
    one, _ = feature_maps({"a": features}, values, kind="classification", steps=(1,))
    scaled, _ = feature_maps({"a": 1e3 * features}, values, kind="classification", steps=(1,))
    np.testing.assert_allclose(one[["x", "y"]], scaled[["x", "y"]], rtol=1e-4, atol=1e-4)
    skewed = features * np.array([1.0, 1.0, 1.0, 1.0, 1e3])
    by_dimension, _ = feature_maps(
        {"a": skewed}, values, kind="classification", steps=(1,), standardize="dimension"
    )
    kept, _ = feature_maps({"a": skewed}, values, kind="classification", steps=(1,))
    assert not np.allclose(by_dimension[["x", "y"]], kept[["x", "y"]])


# ---------------------------------------------------------------------- seeds
def _coords(method, seed, **kwargs):
    values = discrete_values()
    coords, _ = feature_maps(
        {"a": noise()},
        values,
        kind="classification",
        steps=(2,),
        method=method,
        seed=seed,
        **kwargs,
    )
    return coords[["x", "y"]].to_numpy()


@pytest.mark.parametrize(
    "method",
    ["tsne", pytest.param("umap", marks=pytest.mark.slow)],  # UMAP: numba compiles
)
def test_same_seed_same_map(method):
    if method == "umap" and not HAVE_UMAP:
        pytest.skip("umap-learn is not installed")
    np.testing.assert_array_equal(_coords(method, 0), _coords(method, 0))


class _StubUMAP:
    """Stands for ``umap.UMAP`` in the default run (a real fit first compiles numba's code for
    a minute; the slow tests fit the real one): records its arguments, maps to two columns."""

    made: ClassVar[list[dict]] = []

    def __init__(self, **kwargs):
        _StubUMAP.made.append(kwargs)

    def fit_transform(self, x):
        return np.asarray(x, dtype=np.float64)[:, :2]


def test_umap_is_asked_for_the_seed_metric_and_neighbours(monkeypatch):
    """What ``method="umap"`` passes to umap-learn: the seed, the feature set's probe
    distance, neighbours clipped to the trajectories, one thread; ``method_kwargs`` last."""
    stub = types.ModuleType("umap")
    stub.UMAP = _StubUMAP
    monkeypatch.setitem(sys.modules, "umap", stub)
    _StubUMAP.made.clear()
    features = {"Time-Invariant + Embedding": noise()}
    coords, scores = feature_maps(
        features, discrete_values(), kind="classification", steps=(2,), method="umap", seed=7,
        umap_neighbors=100, method_kwargs={"min_dist": 0.3},
    )  # fmt: skip
    (kwargs,) = _StubUMAP.made
    assert kwargs == {
        "n_components": 2,
        "n_neighbors": N - 1,
        "metric": "manhattan",
        "random_state": 7,
        "n_jobs": 1,
        "min_dist": 0.3,
    }
    assert set(scores["method"]) == {"umap"} and len(coords) == N


def test_iterations_are_each_methods_own(monkeypatch):
    """``iterations`` is t-SNE's ``max_iter`` (at least 250) and UMAP's ``n_epochs``."""
    np.testing.assert_array_equal(
        _coords("tsne", 0, iterations=250), _coords("tsne", 0, method_kwargs={"max_iter": 250})
    )
    with pytest.raises(ValueError, match="iterations must be an integer >= 250"):
        _coords("tsne", 0, iterations=100)
    stub = types.ModuleType("umap")
    stub.UMAP = _StubUMAP
    monkeypatch.setitem(sys.modules, "umap", stub)
    _StubUMAP.made.clear()
    _coords("umap", 0, iterations=50)
    assert _StubUMAP.made[0]["n_epochs"] == 50 and "max_iter" not in _StubUMAP.made[0]


def test_tsne_seed_matters_with_random_init():
    random_init = {"method_kwargs": {"init": "random"}}
    assert not np.allclose(_coords("tsne", 0, **random_init), _coords("tsne", 1, **random_init))
    # with the PCA initialisation scikit-learn's t-SNE uses no randomness (documented)
    np.testing.assert_allclose(_coords("tsne", 0), _coords("tsne", 1), atol=1e-6)


@needs_umap
@pytest.mark.slow
def test_umap_seed_matters():
    assert not np.allclose(_coords("umap", 0), _coords("umap", 1))


@needs_umap
@pytest.mark.slow
def test_umap_separates_clusters():
    values = discrete_values()
    _, scores = feature_maps(
        {"a": clustered(values)}, values, kind="classification", steps=(1,), method="umap"
    )
    assert set(scores["method"]) == {"umap"}
    assert (map_scores(scores, "silhouette") > 0.8).all()


@needs_umap
@pytest.mark.slow
def test_umap_leaves_the_openmp_thread_counts_alone():
    """After a UMAP fit, torch's OpenMP runtime had 2 threads (OMP_NUM_THREADS=1) and later
    t-SNE fits ran 100-300 times slower: the counts are restored."""
    before = {i["filepath"]: i["num_threads"] for i in threadpool_info()}
    _coords("umap", 0)
    after = {i["filepath"]: i["num_threads"] for i in threadpool_info()}
    assert {path: after[path] for path in before} == before


def test_missing_umap_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "umap", None)  # import umap raises ImportError
    with pytest.raises(ImportError, match=r"sb3-hiddenparam\[maps\]"):
        _coords("umap", 0)


# ---------------------------------------------------------------------- the figure
def _three_sets(values):
    return {name: clustered(values, seed=i) for i, name in enumerate(FEATURE_SETS)}


@pytest.mark.parametrize("kind", ["classification", "regression"])
def test_plot_writes_a_three_by_three_grid(tmp_path, kind):
    values = discrete_values() if kind == "classification" else np.linspace(0.5, 2.0, N)
    coords, scores = feature_maps(_three_sets(values), values, kind=kind, steps=STEPS)
    path = tmp_path / "maps" / "grid.png"
    fig = plot_feature_maps(coords, scores, path, value_label="gravity_scale")
    panels = [ax for ax in fig.axes if ax.get_title().startswith("step ")]
    assert len(panels) == 9
    assert [ax.get_ylabel() for ax in panels[::3]] == list(FEATURE_SETS)
    words = (
        ("silhouette", "kNN accuracy", "trust.")
        if kind == "classification"
        else ("kNN error", "trustworthiness")
    )
    assert all(word in ax.get_title() for ax in panels for word in words)
    assert all(not ax.get_xticks().size and not ax.get_yticks().size for ax in panels)
    assert len(fig.axes) == 9 + (kind == "regression")  # the colour bar
    assert image.imread(path).ndim == 3
    assert sorted(p.name for p in path.parent.iterdir()) == ["grid.png"]  # no temporary file
    assert len(fig.legends) == (kind == "classification")  # discrete values: one legend


def test_plot_without_path_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    values = discrete_values()
    coords, scores = feature_maps({"a": noise()}, values, kind="classification", steps=(1,))
    fig = plot_feature_maps(coords, scores)
    assert len(fig.axes) == 1 and not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    "change, error, match",
    [
        (lambda c, s: (c.drop(columns="x"), s), ValueError, "coords.*'x'"),
        (lambda c, s: (c, s.iloc[:0]), ValueError, "scores.*empty"),
        (lambda c, s: (c.to_numpy(), s), TypeError, "coords must be a DataFrame"),
    ],
)
def test_plot_rejects_bad_frames(change, error, match):
    values = discrete_values()
    coords, scores = feature_maps({"a": noise()}, values, kind="classification", steps=(1,))
    with pytest.raises(error, match=match):
        plot_feature_maps(*change(coords, scores))


def test_plot_path_needs_a_suffix(tmp_path):
    values = discrete_values()
    coords, scores = feature_maps({"a": noise()}, values, kind="classification", steps=(1,))
    with pytest.raises(ValueError, match="path"):
        plot_feature_maps(coords, scores, tmp_path / "grid")
    assert not list(tmp_path.iterdir())


# ---------------------------------------------------------------------- bad inputs
GOOD = {"a": noise(), "b": noise(seed=2)}


@pytest.mark.parametrize(
    "features, values, options, error, match",
    [
        (GOOD, discrete_values(), {"steps": (2, 4)}, ValueError, r"steps.*\[0, 3\].*\[4\]"),
        (GOOD, discrete_values(), {"steps": (1, 1)}, ValueError, "steps must be distinct"),
        (GOOD, discrete_values(), {"steps": 2}, TypeError, "steps"),
        (GOOD, discrete_values(), {"steps": (-1,)}, ValueError, "steps"),
        (GOOD, discrete_values(), {"method": "pca"}, ValueError, "method.*'tsne', 'umap'.*'pca'"),
        (GOOD, discrete_values(), {"standardize": "z"}, ValueError, "standardize"),
        (GOOD, discrete_values(), {"seed": -1}, ValueError, "seed"),
        (GOOD, discrete_values(), {"kind": "ranking"}, ValueError, "kind"),
        (GOOD, discrete_values(), {"perplexity": 0.0}, ValueError, "perplexity"),
        (GOOD, discrete_values(), {"n_neighbors": 0}, ValueError, "n_neighbors"),
        ({"a": noise(), "b": noise(n=N + 1)}, discrete_values(), {}, ValueError, r"\['b'\].*31"),
        ({"a": noise(), "b": noise(steps=5)}, discrete_values(), {}, ValueError, r"\['b'\]"),
        ({"a": noise()[:, 0]}, discrete_values(), {}, ValueError, r"features\['a'\].*\(N, T\+1"),
        ({"a": np.full((N, 4, 2), np.nan)}, discrete_values(), {}, ValueError, "finite"),
        ({}, discrete_values(), {}, TypeError, "non-empty"),
        (noise(), discrete_values(), {}, TypeError, "features must be a non-empty dict"),
        ({"a": noise(n=5)}, discrete_values(5), {}, ValueError, "at least 10.*N = 5"),
        (GOOD, discrete_values(N - 1), {}, ValueError, r"values.*\(30,\).*\(29,\)"),
        (GOOD, np.ones(N), {}, ValueError, "2 and N - 1.*got 1"),
        (GOOD, np.ones(N), {"kind": "regression"}, ValueError, "range > 0"),
        (GOOD, np.arange(N), {}, ValueError, "distinct values"),
    ],
)
def test_feature_maps_rejects_bad_input(features, values, options, error, match):
    options = {"kind": "classification", "steps": (1,), **options}
    with pytest.raises(error, match=match):
        feature_maps(features, values, **options)


# ---------------------------------------------------------------------- models
@pytest.fixture(scope="module")
def map_data():
    """20 labelled trajectories of 6 transitions (the last mapped step), as the pipeline's."""
    return collect_trajectories(ENV_ID, 20, 6, seed=20_000, progress_bar=False)


@pytest.fixture(scope="module")
def models(baseline_model, ti_model, embedder):
    return FeatureModels(baseline_model, ti_model, embedder)


def test_maps_for_models_smoke(map_data, models, tmp_path):
    coords, scores = maps_for_models(map_data, models, steps=(2, 4, 6))
    assert list(dict.fromkeys(coords["features"])) == list(FEATURE_SETS)
    assert len(coords) == 3 * 3 * 20
    assert set(coords["value"]) <= set(CLASSES)  # HP-MountainCar-v0's gravity scale
    assert set(scores["score_name"]) == {"silhouette", "knn_accuracy", "trustworthiness"}
    assert coords.attrs["parameter"] == "gravity_scale"
    assert scores["score"].between(-1, 1).all()
    fig = plot_feature_maps(coords, scores, tmp_path / "maps.png")
    assert sum(ax.get_title().startswith("step ") for ax in fig.axes) == 9
    again, _ = maps_for_models(map_data, models, steps=(2, 4, 6))
    pd.testing.assert_frame_equal(coords, again)


@pytest.mark.parametrize(
    "options, error, match",
    [
        ({"steps": (2, 7)}, ValueError, r"steps must lie in \[0, 6\]"),
        ({"parameter": "mass"}, ValueError, "parameter.*gravity_scale.*'mass'"),
        ({"method": "pca"}, ValueError, "method"),
    ],
)
def test_maps_for_models_rejects_bad_input(map_data, models, options, error, match):
    with pytest.raises(error, match=match):
        maps_for_models(map_data, models, **{"steps": (2, 4, 6), **options})


def test_maps_for_models_checks_its_inputs(map_data, models, baseline_model):
    with pytest.raises(TypeError, match="models must be FeatureModels"):
        maps_for_models(map_data, baseline_model)
    with pytest.raises(TypeError, match="data must be a TrajectoryDataset"):
        maps_for_models(ENV_ID, models)
    with pytest.raises(ValueError, match="at least 10 trajectories"):
        maps_for_models(map_data[:5], models)


MODELS = Path(os.environ.get("SB3_HP_MODELS", ROOT / "runs" / "mountain_car" / "models"))


@pytest.mark.slow
@pytest.mark.skipif(
    not (MODELS / "embedder.safetensors").exists(),
    reason=f"no paper-scale HP-MountainCar-v0 models in {MODELS} (make demo, or SB3_HP_MODELS=)",
)
def test_paper_scale_embedding_map_separates_more_than_baseline():
    models = RunFolder(MODELS.parent).load_models()
    data = collect_trajectories(ENV_ID, 300, 50, seed=20_000, progress_bar=False)
    _, scores = maps_for_models(data, models)
    silhouette = map_scores(scores, "silhouette")
    assert silhouette["Time-Invariant + Embedding", 15] > silhouette["Baseline", 15]
