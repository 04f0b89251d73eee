"""
How many hidden parameters, over envs and training seeds (issue 10): ``hp-analyze run`` (without
the stateless models of the state effects) per configuration and seed, then three tables:

- the count (``count.csv`` of each run) against the true number, per configuration x seed;
- the per-parameter estimation at the last step (TI + Embedding and Baseline), mean ± sd over
  the training seeds;
- the disentanglement scores per feature set, mean ± sd over the training seeds.

Runs that are finished are reused (delete a run's folder to redo it), and an interrupted one
continues from its checkpoints, so the script can be stopped and started again. ``--recount``
counts the finished runs again from their saved models (``sb3_hiddenparam.explain.count_run``,
a few seconds each) and rewrites their ``count.csv``, e.g. after a change of the count; their
``report.md`` keeps the count of the run.

Run: ``python experiments/count_parameters.py --out runs/count`` (about an hour on 2 cores);
``--quick`` is a tiny smoke test (a test runs it).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import pandas as pd

import gym_hp_envs  # noqa: F401  (registers the HP-* ids)
from sb3_hiddenparam.pipeline import default_config, run_pipeline

#: The towed puck with a wider friction range (its friction otherwise moves it too little).
TOW: dict[str, Any] = {
    "tether_stiffness": 10.0,
    "hidden_param_range": {"table_friction": [0.05, 0.25]},
}
#: name -> (env id, env kwargs, true number of varying hidden parameters)
CONFIGS: dict[str, tuple[str, dict[str, Any], int]] = {
    "mountain_car": ("HP-MountainCar-v0", {}, 1),
    "pusher": ("HP-Pusher-v0", {}, 1),
    "uav_payload": ("HP-UAV-v0", {"hidden": "payload_mass"}, 1),
    "uav_both": ("HP-UAV-v0", {"hidden": ["payload_mass", "ambient_temperature"]}, 2),
    # the pymunk env of the count: the towed puck (its own preset: batches of 64)
    "tow_both": ("HP-PuckTow-v0", {}, 2),
    "tow_mass": ("HP-PuckTow-v0", {"hidden": ["puck_mass"]}, 1),
    "tow_none": ("HP-PuckTow-v0", {"hidden": []}, 0),
    # the served puck (HP-PuckPush-v0's default), and the towed variants it was measured with
    # before HP-PuckTow-v0 had its own id and preset (the UAV's: batches of 256)
    "puck_both": ("HP-PuckPush-v0", {"hidden": ["puck_mass", "table_friction"]}, 2),
    "puck_mass": ("HP-PuckPush-v0", {"hidden": ["puck_mass"]}, 1),
    "puck_none": ("HP-PuckPush-v0", {"hidden": []}, 0),
    # the towing variant (docs/environments.md), not in the default list of runs
    "puck_tether": ("HP-PuckPush-v0", {"tether_stiffness": 10.0}, 2),
    "puck_tether_long": ("HP-PuckPush-v0", {"tether_stiffness": 10.0}, 2),
    # towed, with a friction range whose effect on the towed puck's steps is as large as the
    # mass's (docs/environments.md, "How strongly each parameter shows")
    "puck_tow": ("HP-PuckPush-v0", TOW, 2),
    "puck_tow_mass": ("HP-PuckPush-v0", {"tether_stiffness": 10.0, "hidden": ["puck_mass"]}, 1),
    "puck_tow_none": ("HP-PuckPush-v0", {"tether_stiffness": 10.0, "hidden": []}, 0),
    # the towed puck with three times the world models' epochs (a model told the mass
    # predicted the puck's velocity 15 % better with 240 epochs than with the preset's 80)
    "puck_tow_e240": ("HP-PuckPush-v0", TOW, 2),
    "puck_tow_mass_e240": (
        "HP-PuckPush-v0",
        {"tether_stiffness": 10.0, "hidden": ["puck_mass"]},
        1,
    ),
}
#: name -> pipeline settings that differ from the env's preset (the towed puck's estimates
#: still improved at step 50: its long variant sees the env's whole 100-step episode)
SETTINGS: dict[str, dict[str, Any]] = {
    "puck_tether_long": {"horizon": 100},
    "puck_tow_e240": {"n_epochs": 240},
    "puck_tow_mass_e240": {"n_epochs": 240},
}


def run_one(name: str, seed: int, out: Path, quick: bool) -> Path:
    """The run of configuration ``name`` with ``seed`` (reused when finished)."""
    env_id, env_kwargs, _ = CONFIGS[name]
    folder = out / name / f"seed{seed}"
    if (folder / "config.json").is_file() and (folder / "count.csv").is_file():
        return folder
    config = default_config(
        env_id,
        quick=quick,
        seed=seed,
        env_kwargs=env_kwargs,
        overrides={"n_stateless_seeds": 0, **SETTINGS.get(name, {})},
    )
    start = time.perf_counter()
    run_pipeline(config, folder, progress_bar=False, resume=True)  # a killed run continues
    print(f"{name} seed {seed}: {time.perf_counter() - start:.0f} s", flush=True)
    return folder


def recount(out: Path, names: list[str], seeds: list[int]) -> None:
    """Count every finished run under ``out`` again from its saved models."""
    from sb3_hiddenparam.explain import count_run, load_run, load_run_models
    from sb3_hiddenparam.io import atomic_write_text

    for name in names:
        for seed in seeds:
            folder = out / name / f"seed{seed}"
            if not (folder / "count.csv").is_file():
                continue
            start = time.perf_counter()
            _, config = load_run(folder)
            count = count_run(config, *load_run_models(folder))
            atomic_write_text(folder / "count.csv", count.to_csv(index=False))
            ours = count.set_index("features").loc["Time-Invariant + Embedding", "count"]
            seconds = time.perf_counter() - start
            print(f"{name} seed {seed}: count {ours} ({seconds:.0f} s)", flush=True)


def summarize(out: Path, names: list[str], seeds: list[int]) -> dict[str, pd.DataFrame]:
    """The three tables from the finished runs under ``out``."""
    counts, estimates, scores, times = [], [], [], []
    for name in names:
        truth = CONFIGS[name][2]
        for seed in seeds:
            folder = out / name / f"seed{seed}"
            if not (folder / "count.csv").is_file():
                continue
            count = pd.read_csv(folder / "count.csv").assign(config=name, seed=seed, truth=truth)
            counts.append(count)
            meta = json.loads((folder / "config.json").read_text())
            times.append({"config": name, "seed": seed, "seconds": meta["timings_s"]["total"]})
            results = pd.read_csv(folder / "results.csv")
            if len(results):
                last = results[results["step"] == results["step"].max()]
                estimates.append(last.assign(config=name, seed=seed))
            path = folder / "disentanglement.csv"
            dis = pd.read_csv(path) if path.stat().st_size > 1 else pd.DataFrame()
            if len(dis):
                scores.append(dis.assign(config=name, seed=seed))
    tables: dict[str, pd.DataFrame] = {}
    if counts:
        count = pd.concat(counts, ignore_index=True)
        ours = count[count["features"] == "Time-Invariant + Embedding"]
        wide = ours.pivot_table(index=["config", "truth"], columns="seed", values="count")
        wide.columns = [f"seed {s}" for s in wide.columns]
        wide["right"] = [
            f"{int((ours[(ours['config'] == c)]['count'] == t).sum())}/"
            f"{int((ours['config'] == c).sum())}"
            for c, t in wide.index
        ]
        naive = ours.groupby("config")["twonn_dimension"].agg(["mean", "std"])
        wide["TwoNN (naive)"] = [
            f"{naive.loc[c, 'mean']:.1f} ± {naive.loc[c, 'std']:.1f}" for c, _ in wide.index
        ]
        tables["count"] = wide.reindex([i for n in names for i in wide.index if i[0] == n])
        tables["count_all_features"] = count.pivot_table(
            index=["config", "truth"], columns="features", values="count", aggfunc="mean"
        )
    if estimates:
        est = pd.concat(estimates, ignore_index=True)
        grouped = est.groupby(["config", "parameter", "metric", "features"], sort=False)["mean"]
        table = grouped.agg(["mean", "std", "count"]).round(3).reset_index()
        tables["estimation"] = table.rename(columns={"count": "n_seeds"})
    if scores:
        dis = pd.concat(scores, ignore_index=True)
        columns = ["dci_disentanglement", "dci_completeness", "dci_informativeness", "mig"]
        columns += ["ica_matched", "ica_off_diagonal"]
        grouped = dis.groupby(["config", "features"], sort=False)[columns]
        mean, std = grouped.mean(), grouped.std()
        cells = mean.copy().astype(object)
        for column in columns:
            cells[column] = [
                "—" if pd.isna(m) else f"{m:.3f}" if pd.isna(sd) else f"{m:.3f} ± {sd:.3f}"
                for m, sd in zip(mean[column], std[column], strict=True)
            ]
        tables["disentanglement"] = cells.reset_index()
    if times:
        tables["seconds"] = (
            pd.DataFrame(times).groupby("config", sort=False)["seconds"].agg(["mean", "max"])
        )
    return tables


def main(argv: list[str] | None = None) -> dict[str, pd.DataFrame]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("runs/count"))
    parser.add_argument(
        "--configs", nargs="+", default=list(CONFIGS)[:7], choices=list(CONFIGS)
    )  # the seven of the count; the served and older towed variants on request
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--quick", action="store_true", help="tiny budget: a smoke test")
    parser.add_argument(
        "--summarize-only", action="store_true", help="only print the tables of finished runs"
    )
    parser.add_argument(
        "--recount",
        action="store_true",
        help="count the finished runs again from their saved models, then print the tables",
    )
    args = parser.parse_args(argv)
    if args.recount:
        recount(args.out, args.configs, args.seeds)
    elif not args.summarize_only:
        for seed in args.seeds:  # every configuration once before the next seed
            for name in args.configs:
                run_one(name, seed, args.out, args.quick)
    tables = summarize(args.out, args.configs, args.seeds)
    for title, table in tables.items():
        print(f"\n## {title}\n")
        print(table.to_markdown())
    return tables


if __name__ == "__main__":
    main()
