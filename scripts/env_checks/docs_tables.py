"""The command line the env-check scripts share: ``--csv-dir DIR`` writes their docs tables
(``docs/results``: the Results page "Environments"), ``--quick`` a small run (a smoke test)."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import pandas as pd

from sb3_hiddenparam.io import atomic_write_text


def command(
    doc: str,
    names: Mapping[str, str],
    measure: Callable[[bool], Mapping[str, pd.DataFrame]],
    quick_help: str,
) -> Callable[[Sequence[str] | None], int]:
    """The ``main(argv)`` of a check script whose module docstring is ``doc``: its tables
    ``measure(quick)`` (key -> table), written as ``names`` (key -> file name)."""
    return lambda argv=None: _main(argv, doc, names, measure, quick_help)


def _main(
    argv: Sequence[str] | None,
    doc: str,
    names: Mapping[str, str],
    measure: Callable[[bool], Mapping[str, pd.DataFrame]],
    quick_help: str,
) -> int:
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument(
        "--csv-dir",
        type=Path,
        metavar="DIR",
        help=f"write the tables into DIR as {', '.join(names.values())} (the docs': docs/results)",
    )
    parser.add_argument("--quick", action="store_true", help=quick_help)
    args = parser.parse_args(argv)
    tables = measure(args.quick)
    if args.csv_dir is not None:
        for key, frame in tables.items():
            path = atomic_write_text(args.csv_dir / names[key], frame.to_csv(index=False))
            print(f"wrote {path}")
    return 0
