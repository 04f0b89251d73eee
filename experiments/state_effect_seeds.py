"""State effects with the stateful model's seed varied too.

``hp-analyze run`` compares the run's one stateful world model (its ``state_effect_model``: the
time-invariant GRU by default) with stateless models of three seeds, so its interval covers
the stateless model's seed only. This script fits stateful models of other
seeds on the same training data (collected again with the run's settings: the same data),
pairs each GRU seed ``s`` with the stateless model of seed ``s`` (the run's own where saved),
and pools the pairs: the interval then covers both models' seeds.

    python experiments/state_effect_seeds.py runs/uav_payload --seeds 0 1 2
    python experiments/state_effect_seeds.py runs/mountain_car --quick   # a smoke test

It prints the pooled table (group "all") next to the run's and writes
``state_effect_seeds.csv`` (the pooled table) and ``state_effect_seeds_per_seed.csv`` into
``--out`` (default: the run folder).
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
from sb3_hiddenparam.explain import STATELESS_MODEL, load_run, state_effect_model_path
from sb3_hiddenparam.io import atomic_write_text
from sb3_hiddenparam.mlp_world_model import MLPWorldModel


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument(
        "--quick", action="store_true", help="2 epochs and 20 held-out trajectories (smoke test)"
    )
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    start = time.perf_counter()
    _, config = load_run(args.run_dir)
    models = args.run_dir / "models"
    run_gru = TimeInvariantWorldModel.load(state_effect_model_path(args.run_dir, config))
    data = collect_trajectories(config.env_id, **config.collection_kwargs(), progress_bar=False)
    overrides = {"n_epochs": 2} if args.quick else {}
    grus: dict[int, TimeInvariantWorldModel] = {}
    stateless: dict[int, MLPWorldModel] = {}
    to_fit: list[TimeInvariantWorldModel | MLPWorldModel] = []
    for seed in args.seeds:
        if seed == run_gru.seed and not args.quick:
            grus[seed] = run_gru
        else:
            params = {**run_gru.get_params(), "seed": seed, "progress_bar": False, **overrides}
            grus[seed] = TimeInvariantWorldModel(**params)
            to_fit.append(grus[seed])
        saved = models / STATELESS_MODEL.format(seed=seed)
        if grus[seed] is run_gru and saved.is_file():
            stateless[seed] = MLPWorldModel.load(saved)
        else:
            stateless[seed] = MLPWorldModel.matching(grus[seed], **overrides)
            to_fit.append(stateless[seed])
    fit_concurrently(to_fit, data)
    test = held_out_trajectories(
        config.env_id,
        run_gru,
        n_trajectories=20 if args.quick else config.n_effect_trajectories,
        seed=config.seed,
        env_kwargs=config.env_kwargs,
    )
    tables = [state_effects(grus[s], stateless[s], test).assign(seed=s) for s in args.seeds]
    per_seed = pd.concat(tables, ignore_index=True)
    per_seed.attrs.update(tables[0].attrs)
    pooled = summarize_state_effects(per_seed)
    out = args.out or args.run_dir
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "state_effect_seeds.csv", pooled.to_csv(index=False))
    atomic_write_text(out / "state_effect_seeds_per_seed.csv", per_seed.to_csv(index=False))
    table = pooled[pooled["group"] == "all"].set_index("variable")
    own = args.run_dir / "state_effects.csv"
    if own.is_file():
        run_table = pd.read_csv(own)
        run_table = run_table[run_table["group"] == "all"].set_index("variable")
        table["run: GRU seed 0 only"] = run_table["ratio"]
    print(
        f"{config.env_id} {per_seed.attrs['parameter']}: GRU and stateless seeds {args.seeds} "
        "paired (geometric mean, 95 % t-interval)"
    )
    print(table.drop(columns="group").to_string(float_format="%.2f"))
    print(f"{time.perf_counter() - start:.0f} s; CSVs in {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
