"""How much is knowing the hidden parameters worth to the world model's loss, and how much of
it does the memory recover?

The world models learn the hidden parameters only as far as knowing them lowers the one-step
prediction loss. This diagnostic measures that incentive directly, per configuration of
``experiments/count_configs*.json`` (``hp-analyze count``), on the pipeline's training data and
settings:

- ``stateless``: :class:`~sb3_hiddenparam.MLPWorldModel` on ``(s_t, a_t)``, no memory;
- ``told``: the same MLP with the true hidden parameters appended to every observation
  (the stateless model that is told them, the best a memory of them can do for this decoder);
- ``time_invariant``: the pipeline's time-invariant GRU world model.

All three are fitted on the same trajectories with the same budget (the pipeline's
``n_epochs``, batch and learning rate; :meth:`MLPWorldModel.matching`), and scored on 500
held-out trajectories by the mean absolute one-step error of each state variable in units of
its state change's standard deviation (the models' L1 loss). Per variable and in all: the
``oracle_gain`` (stateless / told error: what the parameters are worth) and the
``memory_gain`` (stateless / time-invariant: what the memory recovers; the state-effect
ratio), and ``recovered``, the share of the told model's drop in error that the memory
achieves (:func:`sb3_hiddenparam.analysis.parameter_value.parameter_value`, the table that
every ``hp-analyze run`` report shows as "Can this be learned here").

    python experiments/parameter_loss_value.py --configs puck_both puck_mass uav_payload \\
        --out runs/loss_value
    python experiments/parameter_loss_value.py --quick --out /tmp/loss_value   # a smoke test
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from sb3_hiddenparam.io import atomic_write_text

#: The count's configurations (``hp-analyze count --configs``): name -> env, kwargs, settings.
CONFIGS = {
    **json.loads((Path(__file__).resolve().parent / "count_configs.json").read_text()),
    **json.loads(
        (Path(__file__).resolve().parent / "count_configs_puck_variants.json").read_text()
    ),
}

N_HELD_OUT = 500


def training_and_held_out(name: str, seed: int, quick: bool) -> tuple[Any, Any, Any]:
    """The pipeline's settings, training data and held-out trajectories of configuration
    ``name`` (the held-out ones with the state effects' seed offset): ``(config, train,
    held_out)``."""
    from sb3_hiddenparam.pipeline import datasets, default_config

    env_id, env_kwargs = CONFIGS[name]["env"], CONFIGS[name].get("env_kwargs", {})
    config = default_config(env_id, quick=quick, seed=seed, env_kwargs=env_kwargs)
    train = datasets.training_data(config)
    held_out = datasets.collect(config, "state_effects", 64 if quick else N_HELD_OUT)
    return config, train, held_out


def measure(name: str, seed: int, quick: bool) -> pd.DataFrame:
    """The three models of configuration ``name``, fitted and scored: one row per variable
    and one ``all`` row."""
    from sb3_hiddenparam import TimeInvariantWorldModel
    from sb3_hiddenparam.analysis import parameter_value, told_data, told_model
    from sb3_hiddenparam.models import MLPWorldModel

    start = time.perf_counter()
    config, train, held_out = training_and_held_out(name, seed, quick)
    world_model = TimeInvariantWorldModel(
        train.observation_space,
        train.action_space,
        time_invariant=True,
        invariant_size=config.invariant_size,
        ordinary_loss_weight=config.ordinary_loss_weight,
        hidden_size=config.hidden_size,
        decoder_sizes=tuple(config.decoder_sizes),
        n_epochs=config.n_epochs,
        batch_size=config.batch_size,
        learning_rate=config.learning_rate,
        seed=seed,
        progress_bar=False,
    )
    stateless = MLPWorldModel.matching(world_model, seed=seed, progress_bar=False).fit(train)
    told = told_model(world_model, train).set_params(seed=seed).fit(told_data(train))
    world_model.fit(train)
    table = parameter_value(stateless, told, world_model, held_out)
    print(f"{name} seed {seed}: {time.perf_counter() - start:.0f} s", flush=True)
    return table.assign(config=name, seed=seed)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", nargs="+", default=["puck_both", "puck_mass", "uav_payload"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("runs/loss_value"))
    parser.add_argument("--quick", action="store_true", help="tiny budget, a smoke test")
    args = parser.parse_args(argv)
    unknown = sorted(set(args.configs) - set(CONFIGS))
    if unknown:
        parser.error(f"--configs: unknown {unknown}; choose from {list(CONFIGS)}")
    import torch

    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    tables = []
    for name in args.configs:
        tables.append(measure(name, args.seed, args.quick))
        table = pd.concat(tables, ignore_index=True)
        atomic_write_text(args.out / "loss_value.csv", table.to_csv(index=False))
    with pd.option_context("display.width", 160, "display.max_rows", 200):
        print(table.round(3).to_string(index=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
