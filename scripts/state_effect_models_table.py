"""The docs table of the state effects with each stateful model: the time-invariant GRU (the
default) and the baseline GRU, beside the paper's (its Tables "Effect of payload mass / ambient
temperature on UAV state variables").

Each argument is ``TI_RUN:BASELINE_RUN``: a finished run and the same configuration run again
with ``--set state_effect_model=baseline``. One row per variable of each run: the time-invariant
GRU's ratio with its 95 % interval, the baseline GRU's ratio and, for HP-UAV-v0, the paper's.
The docs table is written by

    hp-analyze run --env HP-MountainCar-v0 --set state_effect_model=baseline \\
        --out runs/mountain_car_baseline
    (the same for runs/pusher_baseline, runs/uav_payload_baseline, runs/uav_temperature_baseline)
    python scripts/state_effect_models_table.py runs/mountain_car:runs/mountain_car_baseline \\
        runs/pusher:runs/pusher_baseline runs/uav_payload:runs/uav_payload_baseline \\
        runs/uav_temperature:runs/uav_temperature_baseline \\
        --csv docs/results/state_effects_stateful_models.csv
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import pandas as pd
from state_effect_null_table import check_twin, show

#: The paper's error ratios (RNN over MLP) on its UAV, by hidden parameter and our variable
#: names (its "Velocity Roll" is our roll rate).
PAPER = {
    "payload_mass": {
        "position x": 2.42,
        "position y": 2.36,
        "position z": 4.82,
        "roll": 1.72,
        "pitch": 2.16,
        "yaw": 1.78,
        "velocity x": 2.46,
        "velocity y": 2.39,
        "velocity z": 5.25,
        "roll rate": 1.71,
        "pitch rate": 1.71,
        "yaw rate": 1.35,
        "battery": 0.98,
    },
    "ambient_temperature": {
        "position x": 1.52,
        "position y": 1.51,
        "position z": 2.71,
        "roll": 1.17,
        "pitch": 1.20,
        "yaw": 1.27,
        "velocity x": 1.59,
        "velocity y": 1.60,
        "velocity z": 2.70,
        "roll rate": 1.02,
        "pitch rate": 1.00,
        "yaw rate": 1.06,
        "battery": 8.26,
    },
}


def overall(run: Path) -> pd.DataFrame:
    """The run's state effects over all held-out trajectories, indexed by variable."""
    path = run / "state_effects.csv"
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: {run} is not a finished run")
    table = pd.read_csv(path, dtype={"group": str})
    return table[table["group"] == "all"].set_index("variable")


def run_rows(run: Path, baseline: Path) -> pd.DataFrame:
    """One run's rows: the variables with a ratio, the two stateful models and the paper."""
    check_twin(run, baseline)
    meta = json.loads((run / "config.json").read_text())
    parameters = list(meta.get("tasks") or {})
    paper = PAPER.get(parameters[0], {}) if meta["config"]["env_id"] == "HP-UAV-v0" else {}
    ours, theirs = overall(run).dropna(subset=["ratio"]), overall(baseline)
    interval = ours.apply(
        lambda r: f"{r['ratio']:.2f} [{r['ratio_low']:.2f}, {r['ratio_high']:.2f}]", axis=1
    )
    rows = pd.DataFrame(
        {
            "run": run.name,
            "variable": ours.index,
            "time-invariant GRU [95 % interval]": interval.to_numpy(),
            "baseline GRU": theirs["ratio"].reindex(ours.index).round(2).to_numpy(),
            "paper": [paper.get(variable) for variable in ours.index],
        }
    )
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("pairs", nargs="+", help="TI_RUN:BASELINE_RUN")
    parser.add_argument("--csv", type=Path, default=None, help="write the table there")
    args = parser.parse_args(argv)
    parts = []
    for pair in args.pairs:
        run, sep, baseline = pair.partition(":")
        if not sep:
            parser.error(f"pairs are TI_RUN:BASELINE_RUN, got {pair!r}")
        try:
            parts.append(run_rows(Path(run), Path(baseline)))
        except (FileNotFoundError, ValueError) as error:
            parser.error(str(error))
    show(pd.concat(parts, ignore_index=True), args.csv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
