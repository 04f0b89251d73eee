"""How finely a world model told the hidden parameters can predict, by decoder and budget.

What the memory can read of a parameter is bounded by how finely the decoder predicts the
state change the parameter moves: a stateless MLP told the true parameters (appended to every
observation, as in ``parameter_loss_value.py``) is the best such model, and its one-step error
is that bound. This script fits it with the pipeline's settings and with other decoders and
epoch budgets on the pipeline's training data of a configuration of
``experiments/count_configs*.json``, and scores each on 500 held-out trajectories by the mean
absolute one-step error per state variable in units of the state change's sd (the models'
loss).

    python experiments/told_model_budget.py --config puck_tow_mass
    python experiments/told_model_budget.py --quick   # a smoke test

Prints a table and writes ``told_model_budget.csv`` into ``--out``.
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

import gym_hp_envs  # noqa: F401  (registers the HP-* ids)
from sb3_hiddenparam.analysis import normalised_errors, told_data
from sb3_hiddenparam.io import atomic_write_text
from sb3_hiddenparam.models import MLPWorldModel

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the other experiments' helpers
from parameter_loss_value import CONFIGS, training_and_held_out

#: (decoder sizes, epochs, learning rate) per variant; ``None`` takes the pipeline's value.
VARIANTS: tuple[tuple[tuple[int, ...] | None, int | None, float | None], ...] = (
    (None, None, None),
    ((512, 512, 512), None, 1e-3),
    (None, 240, None),
)


def measure(name: str, seed: int, quick: bool) -> pd.DataFrame:
    """The told model of configuration ``name`` per variant: one row per (variant, variable)."""
    config, train, held_out = training_and_held_out(name, seed, quick)
    told, held_out_told = told_data(train), told_data(held_out)
    names = list(train.observation_names)
    rows = []
    for sizes, epochs, rate in VARIANTS:
        decoder = tuple(config.decoder_sizes) if sizes is None else sizes
        n_epochs = config.n_epochs if epochs is None else (3 * config.n_epochs if quick else epochs)
        learning_rate = config.learning_rate if rate is None else rate
        start = time.perf_counter()
        model = MLPWorldModel(
            told.observation_space,
            told.action_space,
            decoder_sizes=decoder,
            n_epochs=n_epochs,
            learning_rate=learning_rate,
            batch_size=config.batch_size,
            seed=seed,
            progress_bar=False,
        ).fit(told)
        delta_std = np.asarray(model.delta_std_, dtype=np.float64)[: len(names)]
        errors = normalised_errors(model, held_out_told, delta_std)
        seconds = time.perf_counter() - start
        variant = f"{list(decoder)}, {n_epochs} epochs, lr {learning_rate:g}"
        rows.extend(
            {
                "config": name,
                "variant": variant,
                "variable": v,
                "error": float(e),
                "seconds": seconds,
            }
            for v, e in zip([*names, "all"], [*errors, errors.mean()], strict=True)
        )
        print(f"{name}: {variant}: {seconds:.0f} s", flush=True)
    return pd.DataFrame(rows)


def main(argv: Sequence[str] | None = None) -> pd.DataFrame:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", default="puck_tow_mass", choices=list(CONFIGS))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("runs/told_model_budget"))
    parser.add_argument("--quick", action="store_true", help="tiny budget, a smoke test")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    table = measure(args.config, args.seed, args.quick)
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out / "told_model_budget.csv", table.to_csv(index=False))
    print(table.pivot(index="variable", columns="variant", values="error").round(4).to_markdown())
    return table


if __name__ == "__main__":
    main()
