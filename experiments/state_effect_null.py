"""State effects with nothing to infer: what the GRU gains over the stateless model when the
hidden parameter is held fixed.

The state-effect table compares a stateful world model (the run's ``state_effect_model``:
the time-invariant GRU by default, or the baseline GRU) with a stateless one (an MLP); a ratio
above 1 says the memory helps. A variable the parameter cannot act on should then come out
near 1; but a memory that also sees the trajectory's earlier transitions (the baseline GRU's)
can help predict the next one whatever the parameter does (a smoother target: the last change
is a good first guess of the next). This script measures that part alone: it collects the
run's training data again with the hidden parameter held at one value (``hidden_param_range``
of width ``1e-6`` of its prior's span), fits the run's stateful model with its settings and a
stateless model with its budget on it, and gives the state-effect ratio of each variable there
(``null_ratio``) beside the run's (``run_ratio``, from the run's ``state_effects.csv``). A
variable whose run ratio is its null ratio owes it to the memory, not to the parameter.

    python experiments/state_effect_null.py runs/uav_temperature
    python experiments/state_effect_null.py runs/mountain_car --quick   # a smoke test

It prints the table and writes ``state_effect_null.csv`` (the null run's table, every group)
and ``state_effect_null_compare.csv`` (group "all": run ratio, null ratio, both intervals)
into ``--out`` (default: the run folder).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import pandas as pd
import torch as th

import gym_hp_envs  # noqa: F401  (registers the HP-* ids)
from sb3_hiddenparam import TimeInvariantWorldModel, collect_trajectories
from sb3_hiddenparam.analysis.state_effects import (
    held_out_trajectories,
    state_effects,
    summarize_state_effects,
)
from sb3_hiddenparam.concurrency import fit_concurrently
from sb3_hiddenparam.explain import STATE_EFFECT_LABELS, load_run, state_effect_model_path
from sb3_hiddenparam.io import atomic_write_text
from sb3_hiddenparam.mlp_world_model import MLPWorldModel

#: The held parameter's range, as a share of its prior's span (a prior needs two ends).
HELD_WIDTH = 1e-6


def held_env_kwargs(
    env_kwargs: dict, task: dict, name: str, value: float | None
) -> tuple[dict, float]:
    """The run's env kwargs with ``name`` held at ``value`` (default: the middle of its prior,
    ``task`` as in the run's ``config.json``: the middle value of a discrete one), and that
    value."""
    if task["kind"] == "classification":
        classes = sorted(task["classes"])
        low, high = float(classes[0]), float(classes[-1])
        middle = float(classes[len(classes) // 2])
    else:
        low, high = float(task["low"]), float(task["high"])
        middle = (low + high) / 2
    held = middle if value is None else float(value)
    if not low <= held <= high:
        raise ValueError(f"--value {held:g} lies outside {name}'s prior [{low:g}, {high:g}]")
    width = HELD_WIDTH * (high - low)
    kwargs = {key: v for key, v in env_kwargs.items() if key != "hidden_param_values"}
    kwargs["hidden_param_range"] = {
        **dict(env_kwargs.get("hidden_param_range") or {}),
        name: (held, held + width),
    }
    return kwargs, held


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--value", type=float, default=None, help="the held value")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument(
        "--quick",
        action="store_true",
        help="200 trajectories, 2 epochs, 20 held-out trajectories (smoke test)",
    )
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    start = time.perf_counter()
    meta, config = load_run(args.run_dir)
    run_gru = TimeInvariantWorldModel.load(state_effect_model_path(args.run_dir, config))
    run_table = pd.read_csv(args.run_dir / "state_effects.csv")
    tasks = meta.get("tasks") or {}
    if len(tasks) != 1:
        raise ValueError(
            f"{args.run_dir}: the null comparison needs a run with one hidden parameter and its "
            f"prior, got {sorted(tasks)}"
        )
    ((name, task),) = tasks.items()
    env_kwargs, held = held_env_kwargs(dict(config.env_kwargs), task, name, args.value)
    collection = {**config.collection_kwargs(), "env_kwargs": env_kwargs}
    if args.quick:
        collection["n_trajectories"] = 200
    data = collect_trajectories(config.env_id, **collection, progress_bar=False)
    overrides = {"n_epochs": 2} if args.quick else {}
    gru = TimeInvariantWorldModel(**{**run_gru.get_params(), "progress_bar": False, **overrides})
    stateless = MLPWorldModel.matching(gru, **overrides)
    fit_concurrently([gru, stateless], data)
    test = held_out_trajectories(
        config.env_id,
        gru,
        n_trajectories=20 if args.quick else config.n_effect_trajectories,
        seed=config.seed,
        env_kwargs=env_kwargs,
    )
    per_seed = state_effects(gru, stateless, test).assign(seed=stateless.seed)
    null = summarize_state_effects(per_seed)
    out = args.out or args.run_dir
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "state_effect_null.csv", null.to_csv(index=False))
    keep = ["ratio", "ratio_low", "ratio_high"]
    run_all = run_table[run_table["group"] == "all"].set_index("variable")[keep]
    null_all = null[null["group"] == "all"].set_index("variable")[keep]
    table = run_all.add_prefix("run_").join(null_all.add_prefix("null_"))
    table["run_over_null"] = table["run_ratio"] / table["null_ratio"]
    atomic_write_text(out / "state_effect_null_compare.csv", table.to_csv())
    print(
        f"{config.env_id}: state-effect ratios of the run ({name} varying) and with {name} held "
        f"at {held:g} (one {STATE_EFFECT_LABELS[config.state_effect_model]} and one stateless "
        f"model, {len(data)} trajectories)"
    )
    print(table.to_string(float_format="%.2f"))
    print(f"{time.perf_counter() - start:.0f} s; CSVs in {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
