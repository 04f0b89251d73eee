"""The docs table of the state effects with nothing to infer, from finished runs that
``hp-analyze explain RUN --null`` has checked (their ``state_effect_null_compare.csv``).

Each argument is a run, or ``RUN:BASELINE_RUN``: the same configuration run again with
``--set state_effect_model=baseline`` and checked the same way, whose null ratio is the table's
``baseline GRU held`` column. One row per variable (in the order of the first run's ratio),
for each run its ratio, the null ratio (the parameter held at the middle of its prior), their
ratio and the baseline GRU's null ratio. The docs table is written by

    hp-analyze explain runs/uav_payload --null
    hp-analyze run --env HP-UAV-v0 --set state_effect_model=baseline --out runs/uav_payload_baseline
    hp-analyze explain runs/uav_payload_baseline --null
    (and the same for uav_temperature, with --env-kwargs hidden=ambient_temperature)
    python scripts/state_effect_null_table.py runs/uav_payload:runs/uav_payload_baseline \\
        runs/uav_temperature:runs/uav_temperature_baseline \\
        --csv docs/results/state_effect_null_uav.csv
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from sb3_hiddenparam.io import atomic_write_text
from sb3_hiddenparam.pipeline import PipelineConfig
from sb3_hiddenparam.pipeline.explain import held_env_kwargs

#: What ``hp-analyze explain --null`` writes into a run folder.
COMPARE_FILE = "state_effect_null_compare.csv"


def check_twin(run: Path, baseline: Path) -> None:
    """
    Check that ``baseline`` is ``run``'s configuration run again with the baseline GRU as the
    stateful model: their settings (``PipelineConfig.differences``) differ in nothing else.

    :raises ValueError: naming the settings that differ
    """
    saved = [
        PipelineConfig.from_saved(json.loads((folder / "config.json").read_text())["config"])
        for folder in (run, baseline)
    ]
    differ = [
        entry
        for entry in saved[0].differences(saved[1], now=f"in {baseline}")
        if not entry.startswith("state_effect_model=")
    ]
    if differ:
        raise ValueError(
            f"{baseline} is not {run} run again with state_effect_model=baseline: "
            + "; ".join(differ)
        )


def show(table: pd.DataFrame, csv: Path | None) -> None:
    """Print the table, and write it to ``csv`` (atomically) when one is given."""
    print(table.to_string(index=False))
    if csv is not None:
        atomic_write_text(csv, table.to_csv(index=False))
        print(f"wrote {csv}", file=sys.stderr)


def held_value(run: Path) -> tuple[str, float]:
    """The run's hidden parameter and the value the null check held it at (its prior's middle)."""
    meta = json.loads((run / "config.json").read_text())
    ((name, task),) = meta["tasks"].items()
    _, held = held_env_kwargs(dict(meta["config"]["env_kwargs"] or {}), task, name, None)
    return name, held


def run_columns(run: Path, baseline: Path | None) -> pd.DataFrame:
    """One run's columns of the table (indexed by variable)."""
    for folder in (run, baseline):
        if folder is not None and not (folder / COMPARE_FILE).is_file():
            raise FileNotFoundError(
                f"{folder / COMPARE_FILE} not found: run `hp-analyze explain {folder} --null` first"
            )
    name, held = held_value(run)
    words = name.replace("_", " ")
    table = pd.read_csv(run / COMPARE_FILE).set_index("variable")
    columns = pd.DataFrame(
        {
            f"{words}: run": table["run_ratio"],
            f"held at {held:g}": table["null_ratio"],
            "run / null": table["run_over_null"],
        }
    )
    if baseline is not None:
        check_twin(run, baseline)
        held_baseline = pd.read_csv(baseline / COMPARE_FILE).set_index("variable")
        columns["baseline GRU held"] = held_baseline["null_ratio"].reindex(columns.index)
    return columns


def null_table(pairs: Sequence[tuple[Path, Path | None]]) -> pd.DataFrame:
    """The docs table: the runs' columns side by side, rounded to 2 decimals (variables
    without a ratio in any run, the observed constants, left out)."""
    parts = [run_columns(run, baseline) for run, baseline in pairs]
    order = parts[0].iloc[:, 0].sort_values(ascending=False).index
    table = pd.concat([part.reindex(order) for part in parts], axis=1).dropna(how="all")
    return table.round(2).reset_index()


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="RUN or RUN:BASELINE_RUN")
    parser.add_argument("--csv", type=Path, default=None, help="write the table there")
    args = parser.parse_args(argv)
    pairs = []
    for spec in args.runs:
        run, _, baseline = spec.partition(":")
        pairs.append((Path(run), Path(baseline) if baseline else None))
    try:
        table = null_table(pairs)
    except (FileNotFoundError, ValueError) as error:
        parser.error(str(error))
    show(table, args.csv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
