"""The automatic settings (``hp-analyze run --auto``) next to an env's preset (or, for an env
without one, the defaults), on the same seed: the estimation at the last step, the world
models' fit time and where early stopping ended.

    hp-analyze run --env HP-MountainCar-v0 --out runs/mountain_car
    hp-analyze run --env HP-MountainCar-v0 --auto --out runs/mountain_car_auto
    python scripts/auto_vs_preset.py runs/mountain_car:runs/mountain_car_auto --csv auto.csv
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import pandas as pd

from sb3_hiddenparam.io import atomic_write_text
from sb3_hiddenparam.pipeline.report import env_label


def compare(preset: Path, auto: Path) -> pd.DataFrame:
    """
    One row per (parameter, feature set): the last step's mean with the preset and with the
    automatic settings, their difference, and each run's fit time and settings.

    :param preset: a finished run with the env's preset
    :param auto: the same env and seed with ``--auto``
    :return: the table
    """
    metas = {
        name: json.loads((run / "config.json").read_text())
        for name, run in (("preset", preset), ("auto", auto))
    }
    if metas["preset"]["config"]["seed"] != metas["auto"]["config"]["seed"]:
        raise ValueError(f"{preset} and {auto} have other seeds: compare runs of the same seed")
    last = {}
    for name, run in (("preset", preset), ("auto", auto)):
        summary = pd.read_csv(run / "results.csv")
        last[name] = summary[summary["step"] == summary["step"].max()].set_index(
            ["parameter", "features"]
        )
    table = last["preset"][["metric"]].copy()
    table["preset"] = last["preset"]["mean"].round(3)
    table["auto"] = last["auto"]["mean"].round(3)
    table["auto - preset"] = (last["auto"]["mean"] - last["preset"]["mean"]).round(3)
    for name, meta in metas.items():
        config = meta["config"]
        table[f"{name} fit s"] = round(float(meta["timings_s"]["fit_world_models"]), 1)
        table[f"{name} settings"] = (
            f"hidden {config['hidden_size']}, decoder {tuple(config['decoder_sizes'])}, "
            f"{config['n_epochs']} epochs of {config['batch_size']}"
            + (f", patience {config['patience']}" if config.get("patience") else "")
            + (", permuted loss only" if config.get("ordinary_loss_weight") == 0 else "")
            + _refit_note(meta.get("time_invariance") or {})
        )
    epochs = metas["auto"].get("epochs") or {}
    table["auto epochs (trained/kept)"] = "; ".join(
        f"{model} {e['trained']}/{e['kept']}" for model, e in epochs.items()
    )
    table = table.reset_index()
    table.insert(0, "env", env_label(metas["preset"]["config"]))
    return table


def _refit_note(check: dict) -> str:
    """The time-invariance check's refit, where the run made one (``config.json``)."""
    if check.get("kept") != "refit":
        return ""
    return (
        f", refitted with the permuted loss only (ratio {check['ratio']:.2f} above "
        f"{check['limit']:g}; after: {check['refit_ratio']:.2f})"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("pairs", nargs="+", help="PRESET_RUN:AUTO_RUN folder pairs")
    parser.add_argument("--csv", type=Path, default=None, help="write the table here too")
    args = parser.parse_args(argv)
    parts = []
    for pair in args.pairs:
        preset, sep, auto = pair.partition(":")
        if not sep:
            parser.error(f"pairs are PRESET_RUN:AUTO_RUN, got {pair!r}")
        parts.append(compare(Path(preset), Path(auto)))
    table = pd.concat(parts, ignore_index=True)
    print(table.to_markdown(index=False))
    if args.csv is not None:
        atomic_write_text(args.csv, table.to_csv(index=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
