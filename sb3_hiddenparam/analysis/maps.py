"""
2-D maps (t-SNE, UMAP) of the three feature sets at a few time steps, each panel scored.

The paper shows, for HP-Pusher, a 3 x 3 grid of t-SNE maps (rows: Baseline, Time-Invariant,
Time-Invariant + Embedding; columns: steps 5, 10 and 15) with one marker per hidden-parameter
value. A map alone invites a reading ("the clusters separate"); here every panel also carries
a number that measures that reading on the map itself, and the map's trustworthiness, which
says whether the map's neighbourhoods are those of the features.

- **Standardisation** (``standardize="global"``, the default): per panel (feature set and
  step), the features are centred and divided by *one* number, their overall standard
  deviation. The feature sets differ in scale by orders of magnitude (a bounded GRU memory
  against an embedding in the units of the bisimulation distance), and one scale makes the
  map's parameters (t-SNE's early exaggeration and learning rate, UMAP's ``min_dist``) act
  alike on all rows, while the *shape* of the feature set (the relative weight of its
  dimensions, hence the kNN probe's neighbours) is kept. ``"dimension"`` z-scores every
  dimension instead (it inflates near-constant units, which in a GRU memory are mostly
  noise); ``"none"`` leaves the features as they are.
- **Distances.** The map of a feature set is computed with the distance the paper's kNN
  probe uses on it (:data:`~sb3_hiddenparam.analysis.KNN_METRICS`: L2 on memories, L1
  on the embedding, the metric it was trained for).
- **Scores.** Computed on the 2-D map (``space="map"``, Euclidean, what the eye sees), and
  the same score on the standardised features (``space="features"``, the probe's distance),
  so that a map that separates more (or less) than its features do shows up:

  - discrete values (``kind="classification"``): the silhouette score of the value labels
    (scikit-learn; 1: tight separated clusters, 0: no structure, < 0: mixed), and the
    leave-one-out kNN accuracy (the majority value of the ``n_neighbors`` nearest other
    points, ties to the smallest value, as scikit-learn's classifier): a map can hold each
    value on its own strands, which the silhouette, a measure of compact clusters, scores
    low and the kNN accuracy high;
  - continuous values (``kind="regression"``): the leave-one-out kNN-regression error of the
    value (mean absolute error of the mean of the ``n_neighbors`` nearest other points,
    divided by the value range: the prior's for a ``parameter_task`` dict, else the observed
    one; predicting the median of a uniform value scores 0.25);
  - both kinds: scikit-learn's ``trustworthiness`` of the map against the standardised
    features (1: every map neighbour is a neighbour in the features).
- **Seeds.** t-SNE (``init="pca"``) and UMAP are given ``random_state=seed``; the same seed
  draws the same map. With the PCA initialisation, scikit-learn's t-SNE uses no other
  randomness: its map is the same for every seed (``method_kwargs={"init": "random"}`` makes
  the seed matter). A seeded UMAP runs on one thread.
"""

from __future__ import annotations

import inspect
import math
import os
import warnings
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from sklearn.manifold import TSNE, trustworthiness
from sklearn.metrics import pairwise_distances, silhouette_score
from threadpoolctl import threadpool_limits

from sb3_hiddenparam.analysis.probes.knn import KNN_METRICS
from sb3_hiddenparam.analysis.tasks import data_tasks
from sb3_hiddenparam.common import check_choice, check_float, check_instance, check_int
from sb3_hiddenparam.data.dataset import TrajectoryDataset
from sb3_hiddenparam.io import save_figure
from sb3_hiddenparam.models.features import FEATURE_SETS, FeatureModels, check_feature_models

#: The map methods: scikit-learn's t-SNE and umap-learn's UMAP.
MAP_METHODS = ("tsne", "umap")
#: The steps of the paper's figure.
MAP_STEPS = (5, 10, 15)
#: Feature standardisation before the map (see the module docstring).
STANDARDIZE = ("global", "dimension", "none")
#: The smallest number of trajectories a map is drawn for.
MIN_TRAJECTORIES = 10
#: Columns of the two frames that :func:`feature_maps` returns.
COORD_COLUMNS = ("features", "step", "trajectory", "x", "y", "value")
SCORE_COLUMNS = ("features", "step", "method", "space", "score_name", "score")
_METHOD_NAMES = {"tsne": "t-SNE", "umap": "UMAP"}
_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*", "<", ">")


def feature_maps(
    features: Mapping[str, np.ndarray],
    values: Any,
    *,
    kind: str | Mapping[str, Any],
    steps: Sequence[int] = MAP_STEPS,
    method: str = "tsne",
    seed: int = 0,
    standardize: str = "global",
    metrics: Mapping[str, str] | None = None,
    n_neighbors: int = 5,
    perplexity: float = 30.0,
    umap_neighbors: int = 15,
    iterations: int | None = None,
    method_kwargs: Mapping[str, Any] | None = None,
    n_jobs: int = 1,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """
    2-D maps of every feature set at every step in ``steps``, and their scores.

    :param features: feature set name -> features (N, T+1, D), e.g. from
        :meth:`~sb3_hiddenparam.FeatureModels.features`; equal N, the trajectories in the same
        order
    :param values: the hidden-parameter value of each trajectory (N,)
    :param kind: ``"classification"`` (discrete values: silhouette score, kNN accuracy) or
        ``"regression"``
        (continuous: kNN-regression error divided by the observed value range), or a
        :func:`~sb3_hiddenparam.analysis.parameter_task` dict (a regression one divides
        by the prior's range)
    :param steps: time steps (numbers of transitions observed) to map, in ``[0, T]``
    :param method: ``"tsne"`` or ``"umap"`` (needs ``pip install sb3-hiddenparam[maps]``)
    :param seed: ``random_state`` of the maps (the same seed draws the same maps)
    :param standardize: ``"global"`` (centre, divide by the overall standard deviation),
        ``"dimension"`` (z-score each dimension) or ``"none"``, per panel
    :param metrics: feature set name -> distance of the map and of the feature-space scores
        (default :data:`KNN_METRICS`, ``"euclidean"`` for other names)
    :param n_neighbors: k of the kNN scores and of the trustworthiness (clipped below N/2)
    :param perplexity: of t-SNE, clipped to at most (N - 1) / 3
    :param umap_neighbors: ``n_neighbors`` of UMAP, clipped to at most N - 1
    :param iterations: iterations of each map (t-SNE's ``max_iter``, at least 250; UMAP's
        ``n_epochs``), or ``None`` for the library's default
    :param method_kwargs: further keyword arguments of ``TSNE`` or ``umap.UMAP`` (they
        override the defaults above, e.g. ``{"init": "random"}``)
    :param n_jobs: t-SNE panels drawn at once, in threads (each panel is seeded, so the maps
        are the same for any value); UMAP's panels are drawn one after the other
    :return: ``(coords, scores)``: ``coords`` has one row per (features, step, trajectory),
        columns ``features``, ``step``, ``trajectory``, ``x``, ``y``, ``value``; ``scores``
        one row per (features, step, space, score_name), columns ``features``, ``step``,
        ``method``, ``space`` (``"map"`` or ``"features"``), ``score_name``
        (``"silhouette"`` and ``"knn_accuracy"``, or ``"knn_nmae"``; and, on the map,
        ``"trustworthiness"``), ``score``
    """
    arrays = _check_features(features)
    n, length = next(iter(arrays.values())).shape[:2]
    values = _check_values(values, n)
    task = _check_kind(kind, values)
    steps = _check_steps(steps, length)
    method = check_choice(method, "method", MAP_METHODS)
    seed = check_int(seed, "seed", low=0)
    standardize = check_choice(standardize, "standardize", STANDARDIZE)
    n_neighbors = check_int(n_neighbors, "n_neighbors", low=1)
    perplexity = check_float(perplexity, "perplexity", low=0.0, low_open=True)
    umap_neighbors = check_int(umap_neighbors, "umap_neighbors", low=2)
    metrics = {name: (metrics or KNN_METRICS).get(name, "euclidean") for name in arrays}
    options: dict[str, Any] = {}
    if iterations is not None:
        iterations = check_int(iterations, "iterations", low=250 if method == "tsne" else 1)
        options["max_iter" if method == "tsne" else "n_epochs"] = iterations
    options.update(method_kwargs or {})
    k = min(n_neighbors, math.ceil(n / 2) - 1)
    n_jobs = check_int(n_jobs, "n_jobs", low=1) if method == "tsne" else 1

    def panel(name: str, step: int) -> tuple[pd.DataFrame, list[dict[str, Any]]]:
        x = _standardized(arrays[name][:, step].astype(np.float64), standardize)
        if method == "tsne":
            mapped = _tsne(x, metrics[name], seed, perplexity, options)
        else:
            mapped = _umap(x, metrics[name], seed, umap_neighbors, options)
        coords = pd.DataFrame(
            {
                "features": name,
                "step": step,
                "trajectory": np.arange(n),
                "x": mapped[:, 0],
                "y": mapped[:, 1],
                "value": values,
            }
        )
        about = {"features": name, "step": step, "method": method}
        rows = [
            {**about, "space": space, "score_name": score_name, "score": score}
            for space, points, metric in (("map", mapped, "euclidean"), ("features", x, None))
            for score_name, score in _value_scores(points, values, task, k, metric or metrics[name])
        ]
        trust = trustworthiness(x, mapped, n_neighbors=k, metric=metrics[name])
        rows.append(
            {**about, "space": "map", "score_name": "trustworthiness", "score": float(trust)}
        )
        return coords, rows

    panels = [(name, step) for name in arrays for step in steps]
    with ThreadPoolExecutor(max_workers=n_jobs) as pool:
        drawn = list(pool.map(lambda p: panel(*p), panels))
    coord_rows = [coords for coords, _ in drawn]
    score_rows = [row for _, rows in drawn for row in rows]
    coords = pd.concat(coord_rows, ignore_index=True)
    return coords, pd.DataFrame(score_rows, columns=list(SCORE_COLUMNS))


def _check_features(features: Any) -> dict[str, np.ndarray]:
    """Features as float arrays (N, T+1, D) of equal N and T+1, with errors naming the set."""
    if not isinstance(features, Mapping) or not features:
        raise TypeError(
            "features must be a non-empty dict of feature set name -> array (N, T+1, D), got "
            f"{type(features).__name__}" + (" (empty)" if isinstance(features, Mapping) else "")
        )
    arrays: dict[str, np.ndarray] = {}
    for name, value in features.items():
        if not isinstance(name, str):
            raise TypeError(f"features' keys must be strings, got {name!r}")
        try:
            array = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError) as error:
            raise TypeError(
                f"features[{name!r}] must be a numeric array (N, T+1, D), got "
                f"{type(value).__name__}"
            ) from error
        if array.ndim != 3 or 0 in array.shape:
            raise ValueError(
                f"features[{name!r}] must be a non-empty array (N, T+1, D), got shape {array.shape}"
            )
        if not np.all(np.isfinite(array)):
            raise ValueError(f"features[{name!r}] must be finite; it holds NaN or inf")
        first = next(iter(arrays.items()), None)
        if first is not None and array.shape[:2] != first[1].shape[:2]:
            raise ValueError(
                f"features[{name!r}] has (N, T+1) = {array.shape[:2]}, expected "
                f"{first[1].shape[:2]} as features[{first[0]!r}]: the feature sets must "
                "describe the same trajectories"
            )
        arrays[name] = array
    n = next(iter(arrays.values())).shape[0]
    if n < MIN_TRAJECTORIES:
        raise ValueError(
            f"features must hold at least {MIN_TRAJECTORIES} trajectories for a map, got N = {n}"
        )
    return arrays


def _check_values(values: Any, n: int) -> np.ndarray:
    try:
        array = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise TypeError(
            f"values must be a numeric array (N,), got {type(values).__name__}"
        ) from error
    if array.shape != (n,):
        raise ValueError(
            f"values must have shape (N,) = ({n},), one per trajectory of the features, got "
            f"shape {array.shape}"
        )
    if not np.all(np.isfinite(array)):
        raise ValueError("values must be finite; they hold NaN or inf")
    return array


def _check_kind(kind: Any, values: np.ndarray) -> dict[str, Any]:
    """The task: ``{"kind": ..., "range": ...}`` (range for regression)."""
    spec: Mapping[str, Any] = kind if isinstance(kind, Mapping) else {"kind": kind}
    name = check_choice(spec.get("kind"), "kind", ("classification", "regression"))
    if name == "classification":
        n_classes = len(np.unique(np.round(values, 6)))
        if not 2 <= n_classes <= len(values) - 1:
            raise ValueError(
                f"kind='classification' needs between 2 and N - 1 = {len(values) - 1} distinct "
                f"values for a silhouette score, got {n_classes}"
            )
        return {"kind": name}
    if "low" in spec and "high" in spec:
        width = float(spec["high"]) - float(spec["low"])
    else:
        width = float(values.max() - values.min())
    if not width > 0:
        raise ValueError(
            f"kind='regression' needs a value range > 0 to normalise the error, got {width}"
        )
    return {"kind": name, "range": width}


def _check_steps(steps: Any, length: int) -> list[int]:
    if isinstance(steps, (str, bytes)) or not isinstance(steps, Sequence) or not steps:
        raise TypeError(f"steps must be a non-empty sequence of integers, got {steps!r}")
    checked = [check_int(step, "steps", low=0) for step in steps]
    late = [step for step in checked if step > length - 1]
    if late:
        raise ValueError(
            f"steps must lie in [0, {length - 1}] (the features hold T+1 = {length} steps, "
            f"after 0 to {length - 1} transitions), got {late}; collect longer trajectories"
        )
    if len(set(checked)) != len(checked):
        raise ValueError(f"steps must be distinct, got {list(steps)}")
    return checked


def _standardized(x: np.ndarray, standardize: str) -> np.ndarray:
    """One panel's features (N, D), standardised as the module docstring says."""
    if standardize == "none":
        return x
    centred = x - x.mean(axis=0)
    if standardize == "global":
        scale = centred.std()
        return centred / scale if scale > 0 else centred
    scale = centred.std(axis=0)
    return centred / np.where(scale > 0, scale, 1.0)


def _tsne(
    x: np.ndarray, metric: str, seed: int, perplexity: float, options: dict[str, Any]
) -> np.ndarray:
    n = len(x)
    kwargs = {
        "n_components": 2,
        "perplexity": min(perplexity, (n - 1) / 3),
        "init": "pca",
        "learning_rate": "auto",
        "metric": metric,
        "random_state": seed,
        **options,
    }
    # honour OMP_NUM_THREADS even where an import (numba's, e.g. by umap) raised the count
    with threadpool_limits(limits=_omp_num_threads(), user_api="openmp"):
        return TSNE(**kwargs).fit_transform(x).astype(np.float64)


def _omp_num_threads() -> int | None:
    """``OMP_NUM_THREADS`` as an int, or ``None`` where it is unset or not a positive int."""
    try:
        value = int(os.environ.get("OMP_NUM_THREADS", ""))
    except ValueError:
        return None
    return value if value > 0 else None


def _umap(
    x: np.ndarray, metric: str, seed: int, n_neighbors: int, options: dict[str, Any]
) -> np.ndarray:
    with threadpool_limits(limits=None):  # restore the OpenMP thread counts (see below)
        try:
            import umap  # lazy: numba's import takes seconds
        except ImportError as error:
            raise ImportError(
                "method='umap' needs umap-learn, which is not installed: "
                "pip install sb3-hiddenparam[maps] (or pip install umap-learn)"
            ) from error
    kwargs: dict[str, Any] = {
        "n_components": 2,
        "n_neighbors": min(n_neighbors, len(x) - 1),
        "metric": metric,
        "random_state": seed,
        "n_jobs": 1,  # what a seeded UMAP runs with anyway; said, so it does not warn
    }
    if "compatibility_layout" in inspect.signature(umap.UMAP).parameters:
        kwargs["compatibility_layout"] = True  # umap-learn 0.6: the 0.5 layout, no warning
    kwargs.update(options)
    # After a UMAP fit (numba's OpenMP threading layer), torch's libgomp, which scikit-learn's
    # t-SNE also runs in once torch is imported, had 2 threads despite OMP_NUM_THREADS=1, and
    # later t-SNE fits spun in OpenMP barriers, 100-300 times slower on a busy 2-core machine:
    # the OpenMP thread counts are restored afterwards.
    with threadpool_limits(limits=None), warnings.catch_warnings():
        # a small map of N points warns that the spectral init uses few eigenvectors
        warnings.filterwarnings("ignore", message=".*(n_jobs|spectral).*")
        return np.asarray(umap.UMAP(**kwargs).fit_transform(x), dtype=np.float64)


def _value_scores(
    points: np.ndarray, values: np.ndarray, task: Mapping[str, Any], k: int, metric: str
) -> list[tuple[str, float]]:
    """
    The silhouette of the value labels and the leave-one-out kNN accuracy, or the
    leave-one-out kNN-regression error of the value divided by the range.
    """
    distances = pairwise_distances(points, metric=metric)
    np.fill_diagonal(distances, np.inf)  # leave one out: a point is not its own neighbour
    nearest = np.argsort(distances, axis=1, kind="stable")[:, :k]
    if task["kind"] == "regression":
        error = np.abs(values[nearest].mean(axis=1) - values).mean()
        return [("knn_nmae", float(error / task["range"]))]
    classes, codes = np.unique(np.round(values, 6), return_inverse=True)
    votes = np.zeros((len(values), len(classes)))
    np.add.at(votes, (np.arange(len(values))[:, None], codes[nearest]), 1)
    accuracy = np.mean(votes.argmax(axis=1) == codes)  # ties: the smallest value
    silhouette = silhouette_score(points, codes, metric=metric)
    return [("silhouette", float(silhouette)), ("knn_accuracy", float(accuracy))]


def plot_feature_maps(
    coords: pd.DataFrame,
    scores: pd.DataFrame,
    path: str | os.PathLike[str] | None = None,
    *,
    value_label: str | None = None,
    title: str | None = None,
    dpi: int = 120,
) -> Figure:
    """
    The grid of maps: one row per feature set, one column per step; discrete values as
    distinct markers and colours (a legend), continuous ones on a colour map (a colour bar).
    Each panel is titled with its map score and the map's trustworthiness.

    :param coords: the coordinates from :func:`feature_maps`
    :param scores: the scores from :func:`feature_maps` (their ``score_name`` says whether the
        values are discrete: ``"silhouette"``)
    :param path: where to save the figure (format from the suffix, e.g. ``.png``), atomically:
        a temporary file in the same folder, then a rename (``None``: not saved)
    :param value_label: the name of the value, the legend's or colour bar's title (default:
        ``coords.attrs["parameter"]``, which :func:`maps_for_models` sets, else ``"value"``)
    :param title: figure title (default: the method)
    :param dpi: resolution of the saved figure
    :return: the figure (a ``matplotlib.figure.Figure``, not registered with pyplot)
    """
    for frame, name, columns in (
        (coords, "coords", COORD_COLUMNS),
        (scores, "scores", SCORE_COLUMNS),
    ):
        if not isinstance(frame, pd.DataFrame):
            raise TypeError(
                f"{name} must be a DataFrame from feature_maps, got {type(frame).__name__}"
            )
        missing = [c for c in columns if c not in frame.columns]
        if missing or frame.empty:
            raise ValueError(
                f"{name} must be a non-empty frame from feature_maps with columns "
                f"{list(columns)}; missing {missing}" + (" (it is empty)" if frame.empty else "")
            )
    dpi = check_int(dpi, "dpi", low=1)
    value_label = value_label or str(coords.attrs.get("parameter") or "value")
    present = list(dict.fromkeys(coords["features"]))
    rows = [f for f in FEATURE_SETS if f in present] + [f for f in present if f not in FEATURE_SETS]
    steps = sorted(set(coords["step"]))
    discrete = bool((scores["score_name"] == "silhouette").any())
    main = "silhouette" if discrete else "knn_nmae"
    lookup = {
        (r.features, r.step, r.space, r.score_name): r.score for r in scores.itertuples(index=False)
    }
    fig = Figure(figsize=(3.1 * len(steps) + 1.4, 3.0 * len(rows)), layout="constrained")
    axes = fig.subplots(len(rows), len(steps), squeeze=False)
    classes = sorted(set(coords["value"])) if discrete else []
    palette = _palette(len(classes))
    norm = Normalize(float(coords["value"].min()), float(coords["value"].max()))
    for i, features in enumerate(rows):
        for j, step in enumerate(steps):
            ax = axes[i, j]
            panel = coords[(coords["features"] == features) & (coords["step"] == step)]
            if discrete:
                for c, value in enumerate(classes):
                    part = panel[panel["value"] == value]
                    ax.scatter(
                        part["x"],
                        part["y"],
                        s=14,
                        color=palette[c],
                        marker=_MARKERS[c % 10],
                        alpha=0.8,
                        linewidths=0,
                    )
            else:
                ax.scatter(
                    panel["x"],
                    panel["y"],
                    s=14,
                    c=panel["value"],
                    cmap="viridis",
                    norm=norm,
                    alpha=0.9,
                    linewidths=0,
                )
            ax.set_title(_panel_title(step, main, lookup, features), fontsize=9)
            ax.set_aspect("equal", adjustable="datalim")  # map distances are isotropic
            ax.set_xticks([])
            ax.set_yticks([])
        axes[i, 0].set_ylabel(features)
    if discrete:
        handles = [
            Line2D([], [], linestyle="", marker=_MARKERS[c % 10], color=palette[c], label=f"{v:g}")
            for c, v in enumerate(classes)
        ]
        fig.legend(handles=handles, title=value_label, loc="outside right center")
    else:
        fig.colorbar(ScalarMappable(norm=norm, cmap="viridis"), ax=axes, label=value_label)
    methods = ", ".join(_METHOD_NAMES.get(m, m) for m in dict.fromkeys(scores["method"]))
    fig.suptitle(title or f"{methods} maps")
    if path is not None:
        save_figure(fig, path, dpi=dpi)
    return fig


def _palette(n: int) -> list[Any]:
    import seaborn as sns

    return list(sns.color_palette("colorblind", max(n, 1)))


def _panel_title(step: int, main: str, lookup: Mapping[tuple, float], features: str) -> str:
    def get(name: str) -> float:
        return lookup.get((features, step, "map", name), float("nan"))

    trust = get("trustworthiness")
    if main == "silhouette":
        return (
            f"step {step} · silhouette {get('silhouette'):.2f}\n"
            f"kNN accuracy {get('knn_accuracy'):.2f} · trust. {trust:.3f}"
        )
    return f"step {step} · kNN error {get('knn_nmae'):.3f}\ntrustworthiness {trust:.3f}"


def maps_for_models(
    data: TrajectoryDataset,
    models: FeatureModels,
    *,
    steps: Sequence[int] = MAP_STEPS,
    seed: int = 0,
    method: str = "tsne",
    parameter: str | None = None,
    **map_options: Any,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """
    The three feature sets of labelled trajectories, mapped (:func:`feature_maps`) and
    coloured by one hidden parameter; discrete or continuous is read from the data's prior
    (else its labels, :func:`~sb3_hiddenparam.analysis.data_tasks`).

    :param data: labelled trajectories of the env the models were fitted on, at least
        ``max(steps)`` transitions long (one point each per panel; the pipeline uses 300
        fresh ones, from the training policy)
    :param models: the fitted models (:class:`~sb3_hiddenparam.FeatureModels`)
    :param steps: the steps to map
    :param seed: seed of the maps
    :param method: ``"tsne"`` or ``"umap"``
    :param parameter: the hidden parameter to colour by (default: the only one)
    :param map_options: further keyword arguments of :func:`feature_maps`
    :return: ``(coords, scores)`` of :func:`feature_maps`; ``coords.attrs["parameter"]`` names
        the parameter
    """
    check_feature_models(models)
    check_instance(data, TrajectoryDataset, "data")
    if len(data) < MIN_TRAJECTORIES:
        raise ValueError(
            f"data must hold at least {MIN_TRAJECTORIES} trajectories for a map, got {len(data)}"
        )
    columns = [str(c) for c in data.hidden_params.columns]
    if parameter is None:
        if len(columns) != 1:
            raise ValueError(f"the data have hidden parameters {columns}: pass parameter=<name>")
        parameter = columns[0]
    elif parameter not in columns:
        raise ValueError(
            f"parameter must be one of the data's hidden parameters {columns}, got {parameter!r}"
        )
    task = data_tasks(data, [parameter])[parameter]
    values = data.hidden_params[parameter].to_numpy()
    coords, scores = feature_maps(
        models.features(data),
        values,
        kind=task,
        steps=steps,
        method=method,
        seed=seed,
        **map_options,
    )
    coords.attrs["parameter"] = parameter  # the default legend title of plot_feature_maps
    return coords, scores
