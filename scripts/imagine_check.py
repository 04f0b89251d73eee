"""Check imagined trajectories against the real env for the world models of a finished run.

Loads ``<run>/models/time_invariant_world_model.safetensors`` and
``baseline_world_model.safetensors`` (``--model`` picks them), reads the env, its kwargs, the
horizon and the collection policy from ``<run>/config.json`` (``load_run``), collects
labelled trajectories (30 per swept value, seed 1001; a continuous parameter: 5 values, so 150)
and 200 held-out ones (seed 2002) with that policy, runs
``sb3_hiddenparam.analysis.check_imagination`` (50 draws, horizon 20, draw seed ``--seed``;
the time-invariant model also with draw seed ``--second-seed``) and prints its summary; writes
the CSVs and the figure of the first draw (``plot_imagined_trajectories``) to ``--out``.

``--csv PATH`` writes the run's rows of the docs table (:func:`docs_rows`: one row per model,
the env's label on the first) into ``PATH``: rows of other envs already there are kept, this
env's (same env id and parameter) are replaced in place, so the table gathers one run after
another. The docs table ``docs/results/imagined_check_envs.csv`` is updated, one finished
run at a time, by

    OMP_NUM_THREADS=1 python scripts/imagine_check.py runs/mountain_car \\
        --out imagine/mountain_car --csv docs/results/imagined_check_envs.csv

(and the same with ``runs/pusher``, ``runs/uav_temperature``, ``runs/uav_hover``).
``--quick`` fits tiny models here instead of reading a run (HP-MountainCar-v0, seconds: numbers
without meaning).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd
import torch as th

import gym_hp_envs  # registers the HP-* ids
from sb3_hiddenparam import TimeInvariantWorldModel
from sb3_hiddenparam.analysis import (
    check_imagination,
    imagine_first_draw,
    parameter_task,
    plot_imagined_trajectories,
)
from sb3_hiddenparam.data import collect_trajectories
from sb3_hiddenparam.io import atomic_write_text
from sb3_hiddenparam.pipeline import load_run

#: The Spearman variable per (env id, hidden parameter): the one the parameter acts on first.
#: Pusher: the shoulder's angular velocity (the torque strength scales the joint accelerations
#: directly; the ball moves only when the arm hits it, so its velocity is often 0 for all
#: values and has no ordering).
DEFAULT_VARIABLES = {
    ("HP-MountainCar-v0", "gravity_scale"): "velocity",
    ("HP-Pusher-v0", "torque_strength"): "shoulder angular velocity",
    ("HP-UAV-v0", "payload_mass"): "velocity z",
    ("HP-UAV-v0", "ambient_temperature"): "battery",
    ("HP-UAVHover-v0", "payload_mass"): "velocity z",
}
#: Units of the hidden parameters in the docs table's env label (none: no unit).
PARAMETER_UNITS = {"payload_mass": "kg", "ambient_temperature": "°C"}
#: Seeds of the labelled and held-out collections (training used the run's seed, 0).
LABELLED_SEED = 1001
HELD_OUT_SEED = 2002
#: The models (``<name>_world_model.safetensors``) and their names in the docs table.
MODELS = {"time_invariant": "Time-Invariant", "baseline": "Baseline"}
#: The docs table's columns (``docs/results/imagined_check_envs.csv``).
DOCS_COLUMNS = (
    "env (parameter)",
    "model",
    "fraction closer",
    "all values closer",
    "matching / farthest error",
    "Spearman mean (median)",
    "draw seed 1: fraction closer / Spearman mean",
)
#: ``--quick``: tiny models, data and check (a smoke test).
QUICK = {
    "env_id": "HP-MountainCar-v0",
    "n_train": 48,
    "horizon": 12,
    "per_value": 8,
    "held_out": 16,
    "draws": 4,
    "check_horizon": 5,
}


def env_label(env_id: str, parameter: str, prior: Mapping[str, Any] | None) -> str:
    """The docs table's env cell: ``HP-X-v0 (parameter words, {values} or U[low, high] unit)``."""
    spec = (prior or {}).get(parameter) or {}
    if spec.get("kind") == "discrete":
        support = "{" + ", ".join(f"{float(v):g}" for v in spec["values"]) + "}"
    elif spec.get("kind") == "uniform":
        unit = PARAMETER_UNITS.get(parameter, "")
        support = f"U[{float(spec['low']):g}, {float(spec['high']):g}]" + (f" {unit}" * bool(unit))
    else:
        support = str(spec.get("kind", "prior unknown"))
    return f"{env_id} ({parameter.replace('_', ' ')}, {support})"


def label_key(label: str) -> tuple[str, str]:
    """The (env id, parameter words) an env cell names: the key of the upsert."""
    env_id, _, rest = label.partition(" (")
    return env_id.strip(), rest.split(",", 1)[0].strip()


def _number(value: float) -> str:
    """A summary figure as the docs table writes it: rounded to 3 decimals, as Python
    prints a float (``0.56``, ``1.0``)."""
    return repr(round(float(value), 3))


def docs_rows(
    label: str,
    summaries: Mapping[str, pd.Series],
    second: Mapping[str, pd.Series],
) -> pd.DataFrame:
    """
    One env's rows of the docs table.

    :param label: the env cell (:func:`env_label`), written on the first row only
    :param summaries: model name (a key of :data:`MODELS`) -> its summary row (draw seed 0)
    :param second: model name -> its summary row with the second draw seed (models without
        one leave the last cell empty)
    :return: the rows (:data:`DOCS_COLUMNS`), every cell a string
    """
    rows = []
    for i, (model, s) in enumerate(summaries.items()):
        again = second.get(model)
        rows.append(
            {
                "env (parameter)": label if i == 0 else "",
                "model": MODELS.get(model, model),
                "fraction closer": _number(s["fraction_closer"]),
                "all values closer": _number(s["fraction_draws_all_closer"]),
                "matching / farthest error": (
                    f"{s['mean_matching_error']:.3f} / {s['mean_farthest_error']:.3f}"
                ),
                "Spearman mean (median)": (
                    f"{_number(s['spearman_mean'])} ({_number(s['spearman_median'])})"
                ),
                "draw seed 1: fraction closer / Spearman mean": (
                    ""
                    if again is None
                    else f"{_number(again['fraction_closer'])} / {_number(again['spearman_mean'])}"
                ),
            }
        )
    return pd.DataFrame(rows, columns=list(DOCS_COLUMNS))


def upsert(table: pd.DataFrame | None, rows: pd.DataFrame) -> pd.DataFrame:
    """
    ``table`` with the env of ``rows`` (its first env cell) replaced by ``rows``, in place
    (appended when the table has none of it). An empty env cell continues the env above.

    :param table: the docs table so far (strings; ``None``: none yet)
    :param rows: one env's rows (:func:`docs_rows`)
    :return: the new table
    :raises ValueError: if ``table`` has other columns than ``rows``
    """
    if table is None or table.empty:
        return rows.reset_index(drop=True)
    if list(table.columns) != list(rows.columns):
        raise ValueError(
            f"the table has columns {list(table.columns)}, not the docs table's "
            f"{list(rows.columns)}"
        )
    env_cells = table.iloc[:, 0].replace("", np.nan).ffill().fillna("")
    key = label_key(rows.iloc[0, 0])
    ours = np.array([label_key(cell) == key for cell in env_cells], dtype=bool)
    if not ours.any():
        return pd.concat([table, rows], ignore_index=True)
    first = int(np.flatnonzero(ours)[0])
    before = table.iloc[:first][~ours[:first]]
    after = table.iloc[first:][~ours[first:]]
    return pd.concat([before, rows, after], ignore_index=True)


def quick_models(
    data: Any,
) -> dict[str, TimeInvariantWorldModel]:
    """Tiny world models fitted on the spot (for ``--quick``)."""
    tiny = {"hidden_size": 8, "n_epochs": 2, "batch_size": 16, "device": "cpu", "seed": 0}
    return {
        name: TimeInvariantWorldModel(
            data.observation_space,
            data.action_space,
            time_invariant=name == "time_invariant",
            progress_bar=False,
            **tiny,
        ).fit(data)
        for name in MODELS
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("run_dir", type=Path, nargs="?", help="a finished hp-analyze run")
    parser.add_argument("--draws", type=int, default=50)
    parser.add_argument("--horizon", type=int, default=20)
    parser.add_argument("--variable", default=None)
    parser.add_argument(
        "--model",
        nargs="+",
        choices=list(MODELS),
        default=list(MODELS),
        help="the world models to check (default: both)",
    )
    parser.add_argument("--per-value", type=int, default=30, help="labelled trajectories per value")
    parser.add_argument("--held-out", type=int, default=200)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--csv", type=Path, default=None, help="the docs table to update")
    parser.add_argument("--seed", type=int, default=0, help="seed of the draws")
    parser.add_argument(
        "--second-seed",
        type=int,
        default=1,
        help="the time-invariant model's second draw seed (the docs table's 'draw seed 1')",
    )
    parser.add_argument("--quick", action="store_true", help="tiny models fitted here")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    started = time.perf_counter()

    if args.quick:
        q = QUICK
        env_id, env_kwargs = q["env_id"], {}
        collect: dict[str, Any] = {"env_kwargs": {}, "progress_bar": False}
        data_horizon, per_value, n_held_out = q["horizon"], q["per_value"], q["held_out"]
        draws, horizon = q["draws"], q["check_horizon"]
        train = collect_trajectories(env_id, q["n_train"], data_horizon, seed=0, **collect)
        parameter = str(train.hidden_params.columns[0])
        task = parameter_task(train.metadata.get("hidden_param_prior"), parameter)
        models = {name: model for name, model in quick_models(train).items() if name in args.model}
        name = "quick"
    else:
        if args.run_dir is None:
            parser.error("run_dir is required (or --quick)")
        meta, config = load_run(args.run_dir)
        parameter, task = meta["parameter"], meta["task"]
        env_id, env_kwargs = config.env_id, dict(config.env_kwargs or {})
        collect = {
            "policy": config.policy,
            "hold_probability": config.hold_probability,
            "env_kwargs": env_kwargs,
            "progress_bar": False,
        }
        data_horizon, per_value, n_held_out = config.horizon, args.per_value, args.held_out
        draws, horizon = args.draws, args.horizon
        models = {
            name: TimeInvariantWorldModel.load(
                args.run_dir / "models" / f"{name}_world_model.safetensors", device="cpu"
            )
            for name in args.model
        }
        name = args.run_dir.name
    n_values = len(task["classes"]) if task["kind"] == "classification" else 5
    labelled = collect_trajectories(
        env_id, per_value * n_values, data_horizon, seed=LABELLED_SEED, **collect
    )
    held_out = collect_trajectories(env_id, n_held_out, data_horizon, seed=HELD_OUT_SEED, **collect)
    variable = args.variable or DEFAULT_VARIABLES.get((env_id, parameter))
    if variable is None:
        parser.error(f"no default --variable for {env_id} / {parameter}; pass one")
    env = gym.make(env_id, **env_kwargs)
    names, units = gym_hp_envs.observation_names(env), gym_hp_envs.observation_units(env)
    units = dict(zip(names, units, strict=True))
    out = args.out or Path("imagine") / name
    out.mkdir(parents=True, exist_ok=True)
    summaries: dict[str, pd.Series] = {}
    second: dict[str, pd.Series] = {}
    try:
        for model_name, model in models.items():
            check = {"variable": variable, "n_draws": draws, "horizon": horizon, "name": parameter}
            results = check_imagination(model, labelled, held_out, env, seed=args.seed, **check)
            summary = results["summary"].assign(model=model_name, draw_seed=args.seed)
            if model_name == "time_invariant":
                again = check_imagination(
                    model, labelled, held_out, env, seed=args.second_seed, **check
                )["summary"].assign(model=model_name, draw_seed=args.second_seed)
                second[model_name] = again.iloc[0]
                summary = pd.concat([summary, again], ignore_index=True)
            summaries[model_name] = summary.iloc[0]
            print(summary.T.to_string(header=False))
            for key, frame in results.items():
                frame.to_csv(out / f"{model_name}_{key}.csv", index=False)
            summary.to_csv(out / f"{model_name}_summary.csv", index=False)
            frame = imagine_first_draw(
                model, labelled, held_out, results["draws"], horizon, name=parameter, env=env
            )
            frame.to_csv(out / f"{model_name}_example.csv", index=False)
            fig = plot_imagined_trajectories(frame, units=units)
            fig.savefig(out / f"{model_name}_imagined.png", dpi=110)
    finally:
        env.close()
    if args.csv is not None:
        label = env_label(env_id, parameter, labelled.metadata.get("hidden_param_prior"))
        rows = docs_rows(label, summaries, second)
        old = None
        if args.csv.is_file():
            old = pd.read_csv(args.csv, dtype=str, keep_default_na=False)
        atomic_write_text(args.csv, upsert(old, rows).to_csv(index=False))
        print(f"updated {args.csv} ({len(rows)} rows of {label})", file=sys.stderr)
    print(f"wrote {out} in {time.perf_counter() - started:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    np.set_printoptions(precision=4)
    sys.exit(main())
