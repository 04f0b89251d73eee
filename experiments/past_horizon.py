"""
Past the training horizon: should the online memory keep running, or be held?

The world models are fitted on trajectory pieces of ``train_horizon`` transitions (the
pipeline: 50), but an SB3 policy acts for whole episodes (HP-MountainCar-v0: 200 steps,
HP-UAV-v0: 400). This script measures, with the paper's protocol (per evaluation seed, fresh
``n_labelled`` labelled and ``n_test`` test trajectories, a kNN estimate of the hidden
parameter from ``knn_scores``), how good the features are at later steps when the memory

- **runs**: the GRU keeps reading every transition (``memory(data)[:, t]``, which
  ``memory_step`` reproduces step by step), or
- **held**: the memory is frozen after ``train_horizon`` transitions
  (``memory(data)[:, min(t, train_horizon)]``, what ``memory_step(..., steps=...,
  hold_after=train_horizon)`` does online).

Two probes per step ``t``:

- **same step** (the paper's): the labelled trajectories' features at step ``t`` too;
- **labelled at H**: the labelled features at the training horizon ``H``, the test features at
  step ``t``. This asks whether the features *drift* past ``H``: a policy trained on features
  of every step sees one feature space, not one per step.

Feature sets: Time-Invariant memory, Time-Invariant + Embedding, and the Baseline memory for
reference. Prints mean ± sd over the evaluation seeds (accuracy for a discrete prior, higher
is better; normalised MAE for a continuous one, lower is better) and writes the per-seed rows
(``--out``) and the summary (``*_summary.csv`` beside it).

``--csv PATH`` writes the docs table (:func:`docs_table`: the same-step probe of the
Time-Invariant and Time-Invariant + Embedding features, memory running or held, one column per
step of ``--steps``) and ``--notes-csv PATH`` the study's other figures (:func:`notes_table`,
all on Time-Invariant + Embedding: held minus running at the last step, mean ± sd over the
seeds and its smallest value; the running memory's drift probe, labelled at H and tested at
the last step; the score at ``--early-step``, before H). The docs tables of
``docs/results/studies.md`` are written, on the paper-scale models of ``make demo``, by

    OMP_NUM_THREADS=1 .venv/bin/python experiments/past_horizon.py --threads 1 \\
        --csv docs/results/past_horizon_mountain_car.csv \\
        --notes-csv docs/results/past_horizon_notes.csv

Other uses:

    .venv/bin/python experiments/past_horizon.py                 # runs/mountain_car/models
    .venv/bin/python experiments/past_horizon.py --env HP-UAV-v0 --models runs/uav_payload/models
    .venv/bin/python experiments/past_horizon.py --quick --out /tmp/q.csv   # tiny, seconds

``--quick`` fits tiny models on the spot and uses the tiny settings of :data:`QUICK`, except
``--horizon``, ``--steps`` and ``--early-step`` where they are given.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import torch as th

import gym_hp_envs  # noqa: F401  (registers the HP envs)
from sb3_hiddenparam import LatentBisimEmbedder, TimeInvariantWorldModel, collect_trajectories
from sb3_hiddenparam.analysis import KNN_METRICS, knn_scores, parameter_task, training_policy
from sb3_hiddenparam.io import atomic_write_text
from sb3_hiddenparam.pipeline import SEED_OFFSETS

ROOT = Path(__file__).resolve().parents[1]
#: Feature sets, in table order (the Baseline memory is a reference).
FEATURES = ("Time-Invariant", "Time-Invariant + Embedding", "Baseline")
MODES = ("running", "held")
#: Tiny settings of ``--quick`` (numbers without meaning: a smoke test).
QUICK = {
    "n_train": 96,
    "train_horizon": 10,
    "horizon": 30,
    "steps": (10, 20, 30),
    "n_seeds": 2,
    "n_labelled": 10,
    "n_test": 12,
    "n_neighbors": 3,
    "early_step": 5,
}
#: The evaluation's defaults (the paper-scale run).
DEFAULTS = {"horizon": 200, "steps": "50,100,200", "early_step": 25}
#: The docs table's feature sets, and the one the notes are about.
DOCS_FEATURES = ("Time-Invariant", "Time-Invariant + Embedding")
NOTES_FEATURES = "Time-Invariant + Embedding"


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[1])
    parser.add_argument("--env", default="HP-MountainCar-v0", help="env id the models fit")
    parser.add_argument(
        "--models",
        type=Path,
        default=ROOT / "runs" / "mountain_car" / "models",
        help="folder with baseline_world_model / time_invariant_world_model / embedder "
        ".safetensors (what hp-analyze run writes into models/)",
    )
    parser.add_argument(
        "--horizon", type=int, default=None, help="evaluation transitions (default 200)"
    )
    parser.add_argument(
        "--steps", default=None, help="steps to score, comma-separated (default 50,100,200)"
    )
    parser.add_argument(
        "--early-step",
        type=int,
        default=None,
        help="also scored, for the notes: a step before the training horizon (default 25)",
    )
    parser.add_argument(
        "--train-horizon",
        type=int,
        default=None,
        help="where 'held' freezes the memory (default: the model's train_horizon_)",
    )
    parser.add_argument("--seeds", type=int, default=5, help="evaluation seeds")
    parser.add_argument("--n-labelled", type=int, default=30)
    parser.add_argument("--n-test", type=int, default=100)
    parser.add_argument("--n-neighbors", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0, help="seed i collects seed+10000+i")
    parser.add_argument("--out", type=Path, default=None, help="per-seed CSV to write")
    parser.add_argument("--csv", type=Path, default=None, help="the docs table to write")
    parser.add_argument("--notes-csv", type=Path, default=None, help="the docs notes to write")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    parser.add_argument("--quick", action="store_true", help="tiny models fitted here")
    return parser.parse_args(argv)


def quick_models(
    env_id: str, train_horizon: int, n_train: int
) -> tuple[TimeInvariantWorldModel, TimeInvariantWorldModel, LatentBisimEmbedder]:
    """Tiny models fitted on the spot (for ``--quick``)."""
    data = collect_trajectories(env_id, n_train, train_horizon, seed=0, progress_bar=False)
    tiny = {"hidden_size": 8, "n_epochs": 2, "batch_size": 32, "device": "cpu"}
    models = [
        TimeInvariantWorldModel(
            data.observation_space,
            data.action_space,
            time_invariant=invariant,
            progress_bar=False,
            **tiny,
        ).fit(data)
        for invariant in (False, True)
    ]
    embedder = LatentBisimEmbedder(
        models[1], n_memories=64, n_state_action_pairs=16, n_steps=20, progress_bar=False
    ).fit(data)
    return models[0], models[1], embedder


def load_models(
    folder: Path,
) -> tuple[TimeInvariantWorldModel, TimeInvariantWorldModel, LatentBisimEmbedder]:
    """The fitted models ``hp-analyze run`` saved in ``folder``."""
    baseline = TimeInvariantWorldModel.load(folder / "baseline_world_model.safetensors", "cpu")
    invariant = TimeInvariantWorldModel.load(
        folder / "time_invariant_world_model.safetensors", "cpu"
    )
    embedder = LatentBisimEmbedder.load(folder / "embedder.safetensors", invariant)
    return baseline, invariant, embedder


def model_train_horizon(model: TimeInvariantWorldModel) -> int:
    """The training horizon a fitted model records (``train_horizon_``, else its data's)."""
    horizon = getattr(model, "train_horizon_", None)
    if horizon is None:
        horizon = (model.data_metadata_ or {}).get("horizon")
    if not isinstance(horizon, int):
        raise SystemExit("the model records no training horizon: pass --train-horizon")
    return horizon


def score_seed(
    features: dict[str, np.ndarray],
    values: np.ndarray,
    task: dict,
    steps: list[int],
    train_horizon: int,
    n_labelled: int,
    n_neighbors: int,
) -> list[dict]:
    """kNN scores at ``steps`` for every feature set, memory mode and probe."""
    rows = []
    held_index = np.minimum(steps, train_horizon)
    for name, array in features.items():
        for mode in MODES:
            at_steps = array[:, steps] if mode == "running" else array[:, held_index]
            anchor = array[:n_labelled, [train_horizon]].repeat(len(steps), axis=1)
            for probe, labelled in (
                ("same step", at_steps[:n_labelled]),
                (f"labelled at {train_horizon}", anchor),
            ):
                scores = knn_scores(
                    labelled,
                    values[:n_labelled],
                    at_steps[n_labelled:],
                    values[n_labelled:],
                    task,
                    n_neighbors=n_neighbors,
                    metric=KNN_METRICS[name],
                )
                rows += [
                    {"features": name, "memory": mode, "probe": probe, "step": s, "value": v}
                    for s, v in zip(steps, scores, strict=True)
                ]
    return rows


def summarize(results: pd.DataFrame) -> pd.DataFrame:
    """Mean and sd over seeds, one row per (probe, features, memory), a column per step."""
    grouped = results.groupby(["probe", "features", "memory", "step"], sort=False)["value"]
    summary = grouped.agg(["mean", "std"]).reset_index()
    summary["cell"] = [
        f"{m:.3f} ± {s:.3f}" for m, s in zip(summary["mean"], summary["std"], strict=True)
    ]
    table = summary.pivot(index=["probe", "features", "memory"], columns="step", values="cell")
    order = {name: i for i, name in enumerate(FEATURES)}
    table = table.sort_index(
        key=lambda c: c.map(order) if c.name == "features" else c.map(lambda v: str(v)),
        ascending=[False, True, False],
    )
    table.columns = [f"step {step}" for step in table.columns]
    return table.reset_index()


def _cell(values: pd.Series, sign: str = "") -> str:
    """``mean ± sd`` over the seeds, 3 decimals (``sign="+"``: the mean with its sign)."""
    return f"{values.mean():{sign}.3f} ± {values.std():.3f}"


def docs_table(results: pd.DataFrame, steps: Sequence[int], train_horizon: int) -> pd.DataFrame:
    """The docs table: the same-step probe of :data:`DOCS_FEATURES`, memory running or held
    (``held after H``), ``mean ± sd`` over the seeds, one column ``step s`` per step."""
    keep = (
        results["probe"].eq("same step")
        & results["features"].isin(DOCS_FEATURES)
        & results["step"].isin(list(steps))
    )
    table = summarize(results[keep]).drop(columns="probe")
    table["memory"] = table["memory"].replace({"held": f"held after {train_horizon}"})
    return table[["features", "memory", *(f"step {step}" for step in steps)]]


def notes_table(
    results: pd.DataFrame, env_id: str, last: int, train_horizon: int, early: int
) -> pd.DataFrame:
    """The study's other figures, on :data:`NOTES_FEATURES`: held minus running at step
    ``last`` (mean ± sd over the seeds, and its smallest value), the running memory's scores
    with the labelled features at ``train_horizon`` and the test features at ``last``, and the
    score at step ``early``."""
    ours = results[results["features"].eq(NOTES_FEATURES)]
    same = ours[ours["probe"].eq("same step")]
    at_last = same[same["step"].eq(last)].pivot_table(
        index="seed", columns="memory", values="value"
    )
    gain = at_last["held"] - at_last["running"]
    drift = ours[
        ours["probe"].eq(f"labelled at {train_horizon}")
        & ours["memory"].eq("running")
        & ours["step"].eq(last)
    ]["value"]
    before = same[same["memory"].eq("running") & same["step"].eq(early)]["value"]
    rows = [
        (
            f"held minus running at step {last}, mean ± sd over the evaluation seeds",
            _cell(gain, "+"),
        ),
        (f"held minus running at step {last}, on every seed", f"at least {gain.min():+.3f}"),
        (
            f"running memory, labelled features at step {train_horizon} and test features at "
            f"step {last}",
            _cell(drift),
        ),
        (f"at step {early}", _cell(before)),
    ]
    return pd.DataFrame(rows, columns=[f"measurement ({NOTES_FEATURES}, {env_id})", "value"])


def main(argv: Sequence[str] | None = None) -> pd.DataFrame:
    args = parse_args(argv)
    th.set_num_threads(args.threads)
    start = time.perf_counter()
    preset = QUICK if args.quick else DEFAULTS
    horizon = args.horizon if args.horizon is not None else preset["horizon"]
    steps = args.steps if args.steps is not None else preset["steps"]
    if isinstance(steps, str):
        steps = [int(s) for s in steps.split(",")]
    steps = list(steps)
    early = args.early_step if args.early_step is not None else preset["early_step"]
    if args.quick:
        q = QUICK
        n_seeds = q["n_seeds"]
        n_labelled, n_test, n_neighbors = q["n_labelled"], q["n_test"], q["n_neighbors"]
        train_horizon = args.train_horizon or q["train_horizon"]
        baseline, invariant, embedder = quick_models(args.env, train_horizon, q["n_train"])
    else:
        n_seeds = args.seeds
        n_labelled, n_test, n_neighbors = args.n_labelled, args.n_test, args.n_neighbors
        baseline, invariant, embedder = load_models(args.models)
        train_horizon = args.train_horizon or model_train_horizon(invariant)
    scored = sorted({*steps, early})
    if max(scored) > horizon or min(scored) < 0 or train_horizon > horizon:
        raise SystemExit(
            f"--steps, --early-step and the training horizon must lie in [0, {horizon}]"
        )
    policy, hold = training_policy(baseline, invariant)
    rows = []
    task: dict = {}
    for i in range(n_seeds):
        eval_seed = args.seed + SEED_OFFSETS["evaluation"] + i
        data = collect_trajectories(
            args.env,
            n_labelled + n_test,
            horizon,
            policy=policy,
            hold_probability=hold,
            seed=eval_seed,
            progress_bar=False,
        )
        parameter = str(data.hidden_params.columns[0])
        task = parameter_task(data.metadata.get("hidden_param_prior"), parameter)
        ti_memory = invariant.memory(data)  # what memory_step gives online, step by step
        features = {
            "Time-Invariant": ti_memory[..., : invariant.invariant_size],
            "Time-Invariant + Embedding": embedder.transform(ti_memory),
            "Baseline": baseline.memory(data),
        }
        values = data.hidden_params[parameter].to_numpy()
        for row in score_seed(
            features, values, task, scored, train_horizon, n_labelled, n_neighbors
        ):
            rows.append({"seed": eval_seed, **row})
    results = pd.DataFrame(rows)
    metric = "accuracy" if task["kind"] == "classification" else "normalised MAE"
    results.insert(len(results.columns) - 1, "metric", metric)
    table = summarize(results)
    better = "higher" if metric == "accuracy" else "lower"
    print(
        f"{args.env}: kNN {metric} ({better} is better), mean ± sd over {n_seeds} evaluation "
        f"seeds ({n_labelled} labelled / {n_test} test trajectories of {horizon} transitions, "
        f"k={n_neighbors}, policy {policy} {hold}); training horizon H = {train_horizon}; "
        f"'held' freezes the memory after H transitions"
    )
    print(table.to_markdown(index=False))
    out = args.out or ROOT / "runs" / "past_horizon" / f"{args.env}.csv"
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, results.to_csv(index=False))
    atomic_write_text(out.with_name(f"{out.stem}_summary.csv"), table.to_csv(index=False))
    print(f"wrote {out} and {out.with_name(out.stem + '_summary.csv')}")
    if args.csv is not None:
        atomic_write_text(args.csv, docs_table(results, steps, train_horizon).to_csv(index=False))
        print(f"wrote {args.csv}")
    if args.notes_csv is not None:
        notes = notes_table(results, args.env, max(steps), train_horizon, early)
        atomic_write_text(args.notes_csv, notes.to_csv(index=False))
        print(f"wrote {args.notes_csv}")
    print(f"time: {time.perf_counter() - start:.1f} s")
    return results


if __name__ == "__main__":
    main(sys.argv[1:])
