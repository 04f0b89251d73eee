"""The paper's evaluation: kNN estimation of the hidden parameter versus time step (and, beyond
the paper, a linear probe on the same labels)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd
from sklearn.linear_model import RidgeCV
from sklearn.neighbors import KNeighborsClassifier, KNeighborsRegressor
from tqdm.auto import tqdm

from sb3_hiddenparam.collect import (
    DEFAULT_HOLD_PROBABILITY,
    DEFAULT_POLICY,
    collect_trajectories,
)
from sb3_hiddenparam.common import check_choice, check_int
from sb3_hiddenparam.data import TrajectoryDataset
from sb3_hiddenparam.embedding import LatentBisimEmbedder, world_model_digest
from sb3_hiddenparam.world_model import TimeInvariantWorldModel

#: Names of the three feature sets compared in the paper, in plotting order.
FEATURE_SETS = ("Baseline", "Time-Invariant", "Time-Invariant + Embedding")
#: kNN distance per feature set: the embedding is trained for L1, memories compared with L2.
KNN_METRICS = {
    "Baseline": "euclidean",
    "Time-Invariant": "euclidean",
    "Time-Invariant + Embedding": "manhattan",
}


#: The probes of :func:`evaluate_hidden_param_estimation`: the paper's k nearest neighbours,
#: and a linear one (ridge regression; for a discrete parameter rounded to its nearest value).
PROBES = ("knn", "linear")
#: The probe settings a run takes: a probe, or ``"auto"`` (:func:`resolve_probe`).
PROBE_CHOICES = (*PROBES, "auto")


def resolve_probe(probe: str, n_parameters: int) -> str:
    """
    The probe a setting stands for: ``"knn"`` or ``"linear"`` as given; ``"auto"`` is the
    paper's kNN for an env with one hidden parameter (or none), the linear probe for several.

    With several parameters the kNN's neighbours among the labelled trajectories are near in
    every parameter at once, and with the paper's 30 labels they cannot be near in each: with
    two uniform parameters its error is 0.069 of the range even when the features are the true
    values (:func:`probe_floor`), against 0.027 with one, so it measures the labels' spread
    more than the features. A linear probe reads each parameter along its own direction of the
    features (its floor is about 0); a run scores the other probe too (``probe_comparison``).

    :param probe: ``"knn"``, ``"linear"`` or ``"auto"``
    :param n_parameters: the hidden parameters the env varies
    :return: ``"knn"`` or ``"linear"``
    """
    check_choice(probe, "probe", PROBE_CHOICES)
    if probe != "auto":
        return probe
    return "linear" if check_int(n_parameters, "n_parameters", low=0) > 1 else "knn"


#: The ridge penalties the linear probe chooses from (by leave-one-out over the labels).
RIDGE_ALPHAS = np.logspace(-4, 3, 15)

#: Evaluation seed ``i`` of :func:`evaluate_hidden_param_estimation` collects its trajectories
#: with seed ``seed + EVAL_SEED_OFFSET + i`` (apart from the training data's ``seed``).
EVAL_SEED_OFFSET = 10_000

#: The columns of :func:`evaluate_hidden_param_estimation`'s results.
RESULT_COLUMNS = ("seed", "parameter", "features", "step", "metric", "value")


def parameter_task(prior: Mapping[str, Any] | None, name: str) -> dict[str, Any]:
    """
    Read from a prior description (``HiddenParamPrior.to_dict()``) whether parameter ``name``
    is a classification task (discrete set) or a regression task (continuous range).

    :return: ``{"kind": "classification", "classes": [...]}`` or
        ``{"kind": "regression", "low": ..., "high": ...}``
    """
    if not prior or name not in prior:
        raise ValueError(
            f"the data carry no prior for hidden parameter {name!r} (metadata "
            "'hidden_param_prior'); collect them from an env that exposes hidden_param_prior"
        )
    spec = prior[name]
    kind = spec.get("kind")
    if kind == "discrete":
        task: dict[str, Any] = {
            "kind": "classification",
            "classes": [float(v) for v in spec["values"]],
        }
        single = len(task["classes"]) == 1
    elif kind == "uniform":
        task = {"kind": "regression", "low": float(spec["low"]), "high": float(spec["high"])}
        single = task["low"] == task["high"]
    else:
        raise ValueError(f"unknown prior kind {kind!r} for {name!r}")
    if single:
        raise ValueError(
            f"hidden parameter {name!r} has a prior with one value only ({spec}): it does not "
            "vary between trajectories, so there is nothing to estimate; give it a set or "
            "range of values, or leave it out of the env's hidden parameters"
        )
    return task


def task_range(task: Mapping[str, Any]) -> tuple[float, float]:
    """The lowest and highest value of a :func:`parameter_task` (its classes' or its range)."""
    if task["kind"] == "classification":
        classes = [float(c) for c in task["classes"]]
        return min(classes), max(classes)
    return float(task["low"]), float(task["high"])


def parameter_tasks(prior: Mapping[str, Any] | None, names: Sequence[str]) -> dict[str, Any]:
    """
    :func:`parameter_task` for each of ``names``, in order.

    :param prior: ``HiddenParamPrior.to_dict()`` of the data
    :param names: the hidden parameters (none: an env without a varying parameter)
    :return: ``{name: task}``
    """
    return {str(name): parameter_task(prior, str(name)) for name in names}


def knn_scores(
    labelled: np.ndarray,
    labels: np.ndarray,
    test: np.ndarray,
    truth: np.ndarray,
    task: Mapping[str, Any],
    *,
    n_neighbors: int = 5,
    metric: str = "euclidean",
) -> np.ndarray:
    """
    kNN score at every time step.

    :param labelled: features (N_l, T+1, D) of the labelled trajectories
    :param labels: their parameter values (N_l,)
    :param test: features (N_t, T+1, D)
    :param truth: true values (N_t,)
    :param task: from :func:`parameter_task`
    :param n_neighbors: k
    :param metric: distance for the neighbours
    :return: (T+1,) accuracy (classification) or MAE divided by the prior's range (regression)
    """
    _check_feature_shapes(labelled, test)
    scores = np.empty(labelled.shape[1])
    for t in range(labelled.shape[1]):
        if task["kind"] == "classification":
            knn = KNeighborsClassifier(n_neighbors=n_neighbors, metric=metric)
            knn.fit(labelled[:, t], np.round(labels, 6).astype(str))
            scores[t] = np.mean(knn.predict(test[:, t]) == np.round(truth, 6).astype(str))
        else:
            knn = KNeighborsRegressor(n_neighbors=n_neighbors, metric=metric)
            knn.fit(labelled[:, t], labels)
            error = np.abs(knn.predict(test[:, t]) - truth).mean()
            scores[t] = error / (task["high"] - task["low"])
    return scores


def linear_scores(
    labelled: np.ndarray,
    labels: np.ndarray,
    test: np.ndarray,
    truth: np.ndarray,
    task: Mapping[str, Any],
) -> np.ndarray:
    """
    Linear-probe score at every time step: a ridge regression of the value on the features
    (its penalty chosen from :data:`RIDGE_ALPHAS` by leave-one-out over the labelled
    trajectories); for a discrete parameter its estimate is rounded to the nearest of the
    classes (the values are ordered numbers: a gravity scale, a torque strength; a
    one-vs-rest linear classifier could never pick the middle of three values lying on one
    feature direction).

    Unlike the kNN, a linear probe does not weigh the parameters by how far each moves the
    features: with several parameters the kNN's neighbours are chosen mostly by the one the
    features spread most (``docs/method.md``, "Per-parameter estimation with several
    parameters"), a linear probe reads each along its own direction.

    :param labelled: features (N_l, T+1, D) of the labelled trajectories
    :param labels: their parameter values (N_l,)
    :param test: features (N_t, T+1, D)
    :param truth: true values (N_t,)
    :param task: from :func:`parameter_task`
    :return: (T+1,) accuracy (classification) or MAE divided by the prior's range (regression)
    """
    _check_feature_shapes(labelled, test)
    scores = np.empty(labelled.shape[1])
    classes = np.asarray(task.get("classes", ()), dtype=np.float64)
    for t in range(labelled.shape[1]):
        estimate = RidgeCV(alphas=RIDGE_ALPHAS).fit(labelled[:, t], labels).predict(test[:, t])
        if task["kind"] == "classification":
            nearest = classes[np.abs(estimate[:, None] - classes[None, :]).argmin(axis=1)]
            scores[t] = np.mean(np.isclose(nearest, truth, rtol=1e-6, atol=1e-9))
        else:
            scores[t] = np.abs(estimate - truth).mean() / (task["high"] - task["low"])
    return scores


def probe_scores(
    labelled: np.ndarray,
    labels: np.ndarray,
    test: np.ndarray,
    truth: np.ndarray,
    task: Mapping[str, Any],
    *,
    probe: str = "knn",
    n_neighbors: int = 5,
    metric: str = "euclidean",
) -> np.ndarray:
    """
    :func:`knn_scores` (``probe="knn"``, with ``n_neighbors`` and ``metric``) or
    :func:`linear_scores` (``probe="linear"``).
    """
    check_choice(probe, "probe", PROBES)
    if probe == "linear":
        return linear_scores(labelled, labels, test, truth, task)
    return knn_scores(labelled, labels, test, truth, task, n_neighbors=n_neighbors, metric=metric)


def _check_feature_shapes(labelled: np.ndarray, test: np.ndarray) -> None:
    if labelled.ndim != 3 or test.ndim != 3 or labelled.shape[1:] != test.shape[1:]:
        raise ValueError(
            f"features must be (N, T+1, D) with equal (T+1, D); got {labelled.shape} and "
            f"{test.shape}"
        )


def feature_sets(
    data: TrajectoryDataset,
    baseline: TimeInvariantWorldModel,
    time_invariant: TimeInvariantWorldModel,
    embedder: LatentBisimEmbedder,
) -> dict[str, np.ndarray]:
    """The three feature sets of the paper for ``data``, each (N, T+1, D)."""
    ti_memory = time_invariant.memory(data)
    return {
        "Baseline": baseline.memory(data),
        "Time-Invariant": ti_memory[..., : time_invariant.invariant_size],
        "Time-Invariant + Embedding": embedder.transform(ti_memory),
    }


def evaluate_hidden_param_estimation(
    env_id: str,
    baseline: TimeInvariantWorldModel,
    time_invariant: TimeInvariantWorldModel,
    embedder: LatentBisimEmbedder,
    *,
    horizon: int,
    n_seeds: int = 5,
    n_labelled: int = 30,
    n_test: int = 100,
    n_neighbors: int = 5,
    probe: str = "knn",
    seed: int = 0,
    parameter: str | Sequence[str] | None = None,
    env_kwargs: dict[str, Any] | None = None,
    policy: str | Callable[..., Any] | None = None,
    hold_probability: float | None = None,
    progress_bar: bool = True,
) -> pd.DataFrame:
    """
    The paper's protocol: for each evaluation seed, collect fresh ``n_labelled`` labelled and
    ``n_test`` test trajectories, compute the three feature sets, and score a kNN estimate of
    each hidden parameter at every time step (one world model and one embedder for all of
    them: the features are learnt without labels). Discrete priors give accuracy; continuous
    ones the mean absolute error divided by the prior's range. ``probe="linear"`` scores a
    linear estimate on the same labels instead (:func:`linear_scores`).

    :param env_id: the env the models were trained on
    :param baseline: world model trained with ``time_invariant=False``
    :param time_invariant: world model trained with ``time_invariant=True``
    :param embedder: embedder fitted on ``time_invariant``
    :param horizon: transitions per evaluation trajectory
    :param n_seeds: evaluation seeds (each with fresh trajectories)
    :param n_labelled: labelled trajectories per seed
    :param n_test: test trajectories per seed
    :param n_neighbors: k of the kNN
    :param probe: ``"knn"`` (the paper's), ``"linear"`` or ``"auto"`` (:func:`resolve_probe`:
        the kNN if the env varies one parameter, the linear probe if it varies several)
    :param seed: base seed; evaluation seed i collects with seed ``seed + EVAL_SEED_OFFSET +
        i`` (10 000)
    :param parameter: the hidden parameter(s) to estimate (default: every one the env reports;
        an env with none gives no rows)
    :param env_kwargs: env keyword arguments (as used for training, or a shifted prior)
    :param policy: data-collection policy of the evaluation trajectories (default: the one the
        world models' training data was collected with, from their ``data_metadata_``, else
        ``"sticky"`` as in ``collect_trajectories`` and the pipeline), so that the models are
        evaluated on the distribution they were trained on
    :param hold_probability: for the ``"sticky"`` policy (default: the training data's, else
        0.8)
    :param progress_bar: show a tqdm bar over seeds
    :return: tidy DataFrame, one row per (seed, parameter, features, step): columns ``seed``,
        ``parameter``, ``features``, ``step``, ``metric`` (``"accuracy"`` or
        ``"normalised_mae"``), ``value``
    """
    _check_models(baseline, time_invariant, embedder)
    horizon = check_int(horizon, "horizon", low=1)
    n_seeds = check_int(n_seeds, "n_seeds", low=1)
    n_neighbors = check_int(n_neighbors, "n_neighbors", low=1)
    n_labelled = check_int(n_labelled, "n_labelled", low=n_neighbors)
    n_test = check_int(n_test, "n_test", low=1)
    seed = check_int(seed, "seed", low=0)
    check_choice(probe, "probe", PROBE_CHOICES)
    if policy is None:
        policy, trained_hold = training_policy(baseline, time_invariant)
        if hold_probability is None:
            hold_probability = trained_hold
    if hold_probability is None:
        hold_probability = DEFAULT_HOLD_PROBABILITY
    rows: list[dict[str, Any]] = []
    for i in tqdm(range(n_seeds), desc="evaluate", unit="seed", disable=not progress_bar):
        eval_seed = seed + EVAL_SEED_OFFSET + i
        data = collect_trajectories(
            env_id,
            n_labelled + n_test,
            horizon,
            policy=policy,
            seed=eval_seed,
            env_kwargs=env_kwargs,
            hold_probability=hold_probability,
            progress_bar=False,
        )
        names = _parameters(data, parameter)
        tasks = parameter_tasks(data.metadata.get("hidden_param_prior"), names)
        if not tasks:
            continue
        used = resolve_probe(probe, len(data.hidden_params.columns))
        features = feature_sets(data, baseline, time_invariant, embedder)
        for name, task in tasks.items():
            values = data.hidden_params[name].to_numpy()
            metric = "accuracy" if task["kind"] == "classification" else "normalised_mae"
            for feature_set, array in features.items():
                scores = probe_scores(
                    array[:n_labelled],
                    values[:n_labelled],
                    array[n_labelled:],
                    values[n_labelled:],
                    task,
                    probe=used,
                    n_neighbors=n_neighbors,
                    metric=KNN_METRICS[feature_set],
                )
                rows.extend(
                    {
                        "seed": eval_seed,
                        "parameter": name,
                        "features": feature_set,
                        "step": step,
                        "metric": metric,
                        "value": float(value),
                    }
                    for step, value in enumerate(scores)
                )
    return pd.DataFrame(rows, columns=RESULT_COLUMNS)


def probe_floor(
    tasks: Mapping[str, Mapping[str, Any]],
    *,
    n_labelled: int = 30,
    n_test: int = 100,
    n_neighbors: int = 5,
    n_draws: int = 200,
    seed: int = 0,
    probe: str = "knn",
) -> pd.Series:
    """
    The best score the probe can give: its score when the features are the true values
    of all the hidden parameters (drawn from their priors, independently), per parameter,
    mean over ``n_draws`` draws of ``n_labelled`` labelled and ``n_test`` test trajectories.
    With several parameters a neighbour close in all of them is rarer, so even perfect
    features leave the kNN an error (two uniform parameters, 30 labels, k=5: normalised MAE
    0.07); the linear probe's floor is about 0 for continuous parameters.

    :param tasks: ``{parameter: task}`` from :func:`parameter_tasks`
    :param n_labelled: labelled trajectories per draw
    :param n_test: test trajectories per draw
    :param n_neighbors: k
    :param n_draws: draws averaged
    :param seed: the seed of the draws
    :param probe: ``"knn"``, ``"linear"`` (:func:`probe_scores`) or ``"auto"``
        (:func:`resolve_probe`, for ``len(tasks)`` parameters)
    :return: the score per parameter (accuracy or normalised MAE, as the probe's)
    """
    n_labelled = check_int(n_labelled, "n_labelled", low=n_neighbors)
    probe = resolve_probe(probe, len(tasks))
    n_draws = check_int(n_draws, "n_draws", low=1)
    rng = np.random.default_rng(seed)
    names = list(tasks)
    scores: dict[str, list[float]] = {name: [] for name in names}
    n = n_labelled + check_int(n_test, "n_test", low=1)
    spans = np.array([high - low for low, high in map(task_range, tasks.values())])
    for _ in range(n_draws):
        values = np.column_stack(
            [
                rng.choice(task["classes"], size=n)
                if task["kind"] == "classification"
                else rng.uniform(task["low"], task["high"], size=n)
                for task in tasks.values()
            ]
        )
        features = (values / spans)[:, None, :]  # one step; the parameters on one scale
        for j, (name, task) in enumerate(tasks.items()):
            score = probe_scores(
                features[:n_labelled],
                values[:n_labelled, j],
                features[n_labelled:],
                values[n_labelled:, j],
                task,
                probe=probe,
                n_neighbors=n_neighbors,
            )
            scores[name].append(float(score[0]))
    return pd.Series({name: float(np.mean(v)) for name, v in scores.items()}, name="floor")


def training_policy(*models: TimeInvariantWorldModel) -> tuple[str, float]:
    """
    The collection policy of the data ``models`` were fitted on, from their ``data_metadata_``
    (``collect_trajectories`` records it); ``("sticky", 0.8)``, the defaults, when the data
    did not say (e.g. a replay buffer, or an archive from 0.1) or named a callable policy.

    :param models: fitted world models
    :return: ``(policy, hold_probability)``
    :raises ValueError: if the models were fitted on data from different policies
    """
    found = set()
    for model in models:
        meta = model.data_metadata_ or {}
        if meta.get("policy") in ("random", "sticky"):
            hold = meta.get("hold_probability")
            found.add((meta["policy"], DEFAULT_HOLD_PROBABILITY if hold is None else float(hold)))
    if len(found) > 1:
        raise ValueError(
            f"the world models were fitted on data from different policies {sorted(found)}; pass "
            "policy= (and hold_probability=) to evaluate_hidden_param_estimation"
        )
    return found.pop() if found else (DEFAULT_POLICY, DEFAULT_HOLD_PROBABILITY)


def summarize_estimation(results: pd.DataFrame) -> pd.DataFrame:
    """
    Mean and spread over seeds of :func:`evaluate_hidden_param_estimation`'s results.

    :return: one row per (parameter, features, step): ``mean``, ``std``, ``min``, ``max``,
        ``n_seeds``
    """
    keys = ["parameter", "features", "step", "metric"]
    if "parameter" not in results.columns:  # results of 0.1, before several parameters
        keys = keys[1:]
    grouped = results.groupby(keys, sort=False)["value"]
    summary = grouped.agg(["mean", "std", "min", "max", "count"]).reset_index()
    summary = summary.rename(columns={"count": "n_seeds"})
    order = {name: i for i, name in enumerate(FEATURE_SETS)}
    first = {name: i for i, name in enumerate(dict.fromkeys(summary.get("parameter", [])))}
    summary = summary.sort_values(
        keys[:-1],
        key=lambda c: (
            c.map(order) if c.name == "features" else c.map(first) if c.name == "parameter" else c
        ),
        kind="stable",
    )
    return summary.reset_index(drop=True)


#: The columns of :func:`compare_probes`.
PROBE_COMPARISON_COLUMNS = (
    "parameter",
    "features",
    "step",
    "metric",
    "probe",
    "mean",
    "std",
    "floor",
)


def compare_probes(
    summaries: Mapping[str, pd.DataFrame], floors: Mapping[str, Mapping[str, float]]
) -> pd.DataFrame:
    """
    The last step of several probes' scores on the same features and labels, side by side.

    :param summaries: probe name -> :func:`summarize_estimation` of its results (each from
        :func:`evaluate_hidden_param_estimation` with the same settings but ``probe``)
    :param floors: probe name -> its :func:`probe_floor` per parameter
    :return: one row per (parameter, features, probe): the last step's ``mean`` and ``std``
        over the evaluation seeds and the probe's ``floor`` (columns
        :data:`PROBE_COMPARISON_COLUMNS`)
    :raises ValueError: if a probe has no floor, or the summaries disagree on the parameters,
        feature sets or last step
    """
    missing = sorted(set(summaries) - set(floors))
    if missing:
        raise ValueError(f"floors has no entry for the probes {missing}")
    tables, shapes = [], set()
    for probe, summary in summaries.items():
        last = summary[summary["step"] == summary["step"].max()]
        shapes.add(tuple(zip(last["parameter"], last["features"], last["step"], strict=True)))
        floor = last["parameter"].map(dict(floors[probe]))
        tables.append(last.assign(probe=probe, floor=floor)[list(PROBE_COMPARISON_COLUMNS)])
    if len(shapes) > 1:
        raise ValueError(
            "the summaries must hold the same parameters, feature sets and last step for every "
            f"probe, got {len(shapes)} different ones"
        )
    order = {name: i for i, name in enumerate(summaries)}
    table = pd.concat(tables, ignore_index=True)
    first = {name: i for i, name in enumerate(dict.fromkeys(table["parameter"]))}
    features = {name: i for i, name in enumerate(FEATURE_SETS)}
    table = table.sort_values(
        ["parameter", "features", "probe"],
        key=lambda c: c.map({"parameter": first, "features": features, "probe": order}[c.name]),
        kind="stable",
    )
    return table.reset_index(drop=True)


def _check_models(baseline: Any, time_invariant: Any, embedder: Any) -> None:
    """Raise unless the three are fitted models and the embedder belongs to ``time_invariant``."""
    for name, model, kind in (
        ("baseline", baseline, TimeInvariantWorldModel),
        ("time_invariant", time_invariant, TimeInvariantWorldModel),
        ("embedder", embedder, LatentBisimEmbedder),
    ):
        if not isinstance(model, kind):
            raise TypeError(f"{name} must be a fitted {kind.__name__}, got {type(model).__name__}")
        model._check_is_fitted()
    if embedder.world_model is not time_invariant and world_model_digest(
        embedder.world_model
    ) != world_model_digest(time_invariant):
        raise ValueError(
            "embedder was fitted on another world model than time_invariant (weights differ); "
            "pass the world model the embedder was fitted on"
        )


def _only_parameter(data: TrajectoryDataset) -> str:
    columns = list(data.hidden_params.columns)
    if len(columns) != 1:
        raise ValueError(f"the env has hidden parameters {columns}: pass parameter=<name>")
    return str(columns[0])


def _parameters(data: TrajectoryDataset, parameter: str | Sequence[str] | None) -> list[str]:
    """The parameters to score: ``parameter`` (checked against the data's), or all of them."""
    columns = [str(c) for c in data.hidden_params.columns]
    if parameter is None:
        return columns
    names = [parameter] if isinstance(parameter, str) else [str(p) for p in parameter]
    unknown = [name for name in names if name not in columns]
    if unknown:
        raise ValueError(
            f"parameter must name the env's hidden parameters {columns}, got {unknown} too"
        )
    return names
