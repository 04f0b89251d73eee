"""Draw the 3 x 3 grid of feature-space maps for fitted models and print its scores.

Loads the three models that ``hp-analyze run`` writes into ``<run>/models``, collects fresh
trajectories, maps the three feature sets at steps 5, 10 and 15 with t-SNE or UMAP
(``sb3_hiddenparam.analysis.maps_for_models``) and writes the figure; the table of the panels'
scores (on the map and on the features, and the map's trustworthiness) goes to stdout.

    python scripts/feature_maps.py --models runs/mountain_car/models --env HP-MountainCar-v0 \\
        --method tsne --out docs/_static/maps_mountain_car_tsne.png
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import pandas as pd

import gym_hp_envs  # noqa: F401  (registers the HP-* ids)
from sb3_hiddenparam import LatentBisimEmbedder, TimeInvariantWorldModel
from sb3_hiddenparam.analysis import MAP_METHODS, maps_for_models, plot_feature_maps
from sb3_hiddenparam.analysis.maps import SCORE_COLUMNS
from sb3_hiddenparam.io import atomic_write_text

MODEL_FILES = (
    "baseline_world_model.safetensors",
    "time_invariant_world_model.safetensors",
    "embedder.safetensors",
)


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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", type=Path, required=True, help="folder of the three models")
    parser.add_argument("--env", required=True, help="the env id the models were trained on")
    parser.add_argument("--method", choices=MAP_METHODS, default="tsne")
    parser.add_argument("--out", type=Path, required=True, help="the figure (e.g. maps.png)")
    parser.add_argument("--scores", type=Path, help="also write the scores as CSV here")
    parser.add_argument("--n-trajectories", type=int, default=300)
    parser.add_argument("--horizon", type=int, help="transitions collected (default: 15)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--parameter", help="hidden parameter (default: the env's only one)")
    args = parser.parse_args(argv)
    missing = [name for name in MODEL_FILES if not (args.models / name).is_file()]
    if missing:
        parser.error(f"--models {args.models} lacks {missing} (hp-analyze run writes them)")
    baseline = TimeInvariantWorldModel.load(args.models / MODEL_FILES[0])
    time_invariant = TimeInvariantWorldModel.load(args.models / MODEL_FILES[1])
    embedder = LatentBisimEmbedder.load(args.models / MODEL_FILES[2], time_invariant)
    start = time.perf_counter()
    coords, scores = maps_for_models(
        args.env,
        baseline,
        time_invariant,
        embedder,
        n_trajectories=args.n_trajectories,
        horizon=args.horizon,
        seed=args.seed,
        method=args.method,
        parameter=args.parameter,
    )
    name = args.method.upper() if args.method == "umap" else "t-SNE"
    plot_feature_maps(
        coords,
        scores,
        args.out,
        title=f"{args.env}: {name} maps of the feature sets ({args.n_trajectories} trajectories)",
    )
    if args.scores:
        atomic_write_text(args.scores, scores[list(SCORE_COLUMNS)].to_csv(index=False))
    print(score_table(scores).to_markdown(index=False, floatfmt=".3f"))
    print(f"\nwrote {args.out} in {time.perf_counter() - start:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
