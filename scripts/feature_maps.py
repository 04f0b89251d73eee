"""Draw the 3 x 3 grid of feature-space maps for fitted models and print its scores.

Loads the three models that ``hp-analyze run`` writes into ``<run>/models``, collects fresh
trajectories with the models' training policy and env (seed ``--seed`` + 20 000, the
pipeline's seed of its maps: ``SEED_OFFSETS["maps"]``), maps the three feature sets at steps
5, 10 and 15 with t-SNE and/or UMAP (``sb3_hiddenparam.analysis.maps_for_models``, once per
``--method``, on the same trajectories) and writes the figures (``--out``; with several
methods one per method, ``<stem>_<method>.png``); the table of the panels' scores (on the map
and on the features, and the map's trustworthiness) goes to stdout, the raw scores to
``--scores``.

``--csv PATH`` writes the docs table (:func:`docs_table`). For a discrete parameter (the
mountain car's gravity scale): one row per (method, feature set), a column per step, cells
``map silhouette / map kNN accuracy (features' silhouette)``, and a last row with the range of
every panel's trustworthiness. For a continuous parameter (HP-UAVHover-v0's payload mass): one
row per feature set, cells ``map kNN-regression error (the features')`` and a column with the
row's trustworthiness (with several methods, a first column ``method``). The docs tables of
``docs/results/understanding.md`` are written, on the paper-scale models, by

    OMP_NUM_THREADS=1 python scripts/feature_maps.py --models runs/mountain_car/models \\
        --horizon 50 --method tsne umap --threads 1 \\
        --csv docs/results/maps_tsne_umap_mountain_car.csv
    OMP_NUM_THREADS=1 python scripts/feature_maps.py --models runs/uav_hover/models \\
        --horizon 50 --method tsne --threads 1 --csv docs/results/maps_uav_hover.csv

(add ``--out docs/_static/maps_mountain_car.png`` for the figures). ``--quick`` fits tiny
models here (HP-MountainCar-v0, a smoke test of seconds: numbers without meaning).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import pandas as pd
import torch as th

import gym_hp_envs  # noqa: F401  (registers the HP-* ids)
from sb3_hiddenparam import (
    FeatureModels,
    LatentBisimEmbedder,
    TimeInvariantWorldModel,
    collect_trajectories,
)
from sb3_hiddenparam.analysis import MAP_METHODS, maps_for_models, plot_feature_maps
from sb3_hiddenparam.io import atomic_write_text
from sb3_hiddenparam.pipeline import SEED_OFFSETS

MODEL_FILES = (
    "baseline_world_model.safetensors",
    "time_invariant_world_model.safetensors",
    "embedder.safetensors",
)
#: The methods' names in the tables and titles.
METHOD_NAMES = {"tsne": "t-SNE", "umap": "UMAP"}
#: ``--quick``: tiny models and few trajectories (a smoke test).
QUICK = {"env": "HP-MountainCar-v0", "n_train": 48, "train_horizon": 15, "n_trajectories": 30}


def score_table(scores: pd.DataFrame) -> pd.DataFrame:
    """One row per (features, space, score), one column per step."""
    table = scores.pivot_table(
        index=["features", "space", "score_name"], columns="step", values="score", sort=False
    )
    table.columns = [f"step {step}" for step in table.columns]
    table = table.reset_index()
    order = {"silhouette": 0, "knn_accuracy": 1, "knn_nmae": 0, "trustworthiness": 2}
    key = table["space"].eq("features") + 10 * table["score_name"].map(order).fillna(3)
    table = table.assign(_key=key).sort_values(["_key"], kind="stable")
    rank = {name: i for i, name in enumerate(dict.fromkeys(scores["features"]))}
    table = table.sort_values("features", key=lambda c: c.map(rank), kind="stable")
    return table.drop(columns="_key")


def _range(values: pd.Series) -> str:
    """``low to high`` (3 decimals), one number where they agree to 3 decimals."""
    low, high = f"{values.min():.3f}", f"{values.max():.3f}"
    return low if low == high else f"{low} to {high}"


def docs_table(scores: pd.DataFrame) -> pd.DataFrame:
    """
    The docs table of the scores of one or several methods (see the module docstring).

    :param scores: :func:`~sb3_hiddenparam.analysis.feature_maps`' scores, the methods'
        concatenated (column ``method``)
    :return: the table, every cell a string
    """
    methods = list(dict.fromkeys(scores["method"]))
    features = list(dict.fromkeys(scores["features"]))
    steps = list(dict.fromkeys(scores["step"]))
    score = scores.set_index(["method", "features", "step", "space", "score_name"])["score"]
    classification = "silhouette" in set(scores["score_name"])
    rows = []
    for method in methods:
        for name in features:
            row = {"method": METHOD_NAMES.get(method, method), "features": name}
            for step in steps:
                key = (method, name, step)
                if classification:
                    row[f"step {step}"] = (
                        f"{score[(*key, 'map', 'silhouette')]:.2f} / "
                        f"{score[(*key, 'map', 'knn_accuracy')]:.2f} "
                        f"({score[(*key, 'features', 'silhouette')]:.2f})"
                    )
                else:
                    row[f"step {step}"] = (
                        f"{score[(*key, 'map', 'knn_nmae')]:.3f} "
                        f"({score[(*key, 'features', 'knn_nmae')]:.3f})"
                    )
            if not classification:
                trust = scores[
                    scores["method"].eq(method)
                    & scores["features"].eq(name)
                    & scores["score_name"].eq("trustworthiness")
                ]["score"]
                row["trustworthiness"] = _range(trust)
            rows.append(row)
    table = pd.DataFrame(rows)
    if classification:
        trust = scores[scores["score_name"].eq("trustworthiness")]["score"]
        last = {"method": "both" if len(methods) == 2 else ", ".join(table["method"].unique())}
        last |= {"features": "trustworthiness of every panel", f"step {steps[0]}": _range(trust)}
        table = pd.concat([table, pd.DataFrame([last])], ignore_index=True).fillna("")
    elif len(methods) == 1:
        table = table.drop(columns="method")
    return table


def quick_models() -> tuple[TimeInvariantWorldModel, TimeInvariantWorldModel, LatentBisimEmbedder]:
    """Tiny models fitted on the spot (for ``--quick``)."""
    data = collect_trajectories(
        QUICK["env"], QUICK["n_train"], QUICK["train_horizon"], seed=0, progress_bar=False
    )
    tiny = {"hidden_size": 8, "n_epochs": 2, "batch_size": 16, "device": "cpu", "seed": 0}
    baseline, invariant = (
        TimeInvariantWorldModel(
            data.observation_space,
            data.action_space,
            time_invariant=time_invariant,
            progress_bar=False,
            **tiny,
        ).fit(data)
        for time_invariant in (False, True)
    )
    embedder = LatentBisimEmbedder(
        invariant, n_memories=64, n_state_action_pairs=16, n_steps=20, seed=0, progress_bar=False
    ).fit(data)
    return baseline, invariant, embedder


def figure_path(out: Path, method: str, n_methods: int) -> Path:
    """``--out`` itself for one method, else ``<stem>_<method><suffix>`` beside it."""
    return out if n_methods == 1 else out.with_name(f"{out.stem}_{method}{out.suffix}")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", type=Path, help="folder of the three models")
    parser.add_argument(
        "--env", help="the env id the models were trained on (default: the one they record)"
    )
    parser.add_argument(
        "--method",
        nargs="+",
        choices=MAP_METHODS,
        default=["tsne"],
        help="one map per method, on the same trajectories",
    )
    parser.add_argument("--out", type=Path, help="the figure (e.g. maps.png); default: none")
    parser.add_argument("--scores", type=Path, help="also write the scores as CSV here")
    parser.add_argument("--csv", type=Path, help="also write the docs table here")
    parser.add_argument("--n-trajectories", type=int, default=300)
    parser.add_argument("--horizon", type=int, help="transitions collected (default: 15)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--parameter", help="hidden parameter (default: the env's only one)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    parser.add_argument("--quick", action="store_true", help="tiny models fitted here")
    args = parser.parse_args(argv)
    th.set_num_threads(args.threads)
    if args.quick:
        baseline, time_invariant, embedder = quick_models()
        n_trajectories = QUICK["n_trajectories"]
    else:
        if args.models is None:
            parser.error("--models is required (or --quick)")
        missing = [name for name in MODEL_FILES if not (args.models / name).is_file()]
        if missing:
            parser.error(f"--models {args.models} lacks {missing} (hp-analyze run writes them)")
        baseline = TimeInvariantWorldModel.load(args.models / MODEL_FILES[0], "cpu")
        time_invariant = TimeInvariantWorldModel.load(args.models / MODEL_FILES[1], "cpu")
        embedder = LatentBisimEmbedder.load(args.models / MODEL_FILES[2], time_invariant)
        n_trajectories = args.n_trajectories
    models = FeatureModels(baseline, time_invariant, embedder)
    recorded = time_invariant.data_metadata_ or {}
    env_id = args.env or recorded.get("env_id")
    if env_id is None:
        parser.error("the models record no env id: pass --env")
    env_kwargs = recorded.get("env_kwargs") if env_id == recorded.get("env_id") else None
    policy, hold = models.training_policy()
    start = time.perf_counter()
    data = collect_trajectories(
        env_id,
        n_trajectories,
        args.horizon or 15,
        policy=policy,
        hold_probability=hold,
        seed=args.seed + SEED_OFFSETS["maps"],
        env_kwargs=env_kwargs or None,
        progress_bar=False,
    )
    all_scores = []
    for method in args.method:
        coords, scores = maps_for_models(
            data, models, seed=args.seed, method=method, parameter=args.parameter
        )
        all_scores.append(scores)
        if args.out is not None:
            path = figure_path(args.out, method, len(args.method))
            title = f"{env_id}: {METHOD_NAMES[method]} maps of the feature sets"
            plot_feature_maps(
                coords, scores, path, title=f"{title} ({n_trajectories} trajectories)"
            )
            print(f"wrote {path}", file=sys.stderr)
        print(f"\n{METHOD_NAMES[method]}:")
        print(score_table(scores).to_markdown(index=False, floatfmt=".3f"))
    scores = pd.concat(all_scores, ignore_index=True)
    if args.scores:
        atomic_write_text(args.scores, scores.to_csv(index=False))
    if args.csv:
        atomic_write_text(args.csv, docs_table(scores).to_csv(index=False))
        print(f"wrote {args.csv}", file=sys.stderr)
    print(f"\nmaps in {time.perf_counter() - start:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
