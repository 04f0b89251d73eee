"""The HP-MountainCar-v0 pipeline on an accelerator and on the CPU, in one process: each run's
stage times (``timings.csv``) side by side, and the last-step table of each (``results.csv``).
``scripts/gpu_check.sh`` checks for CUDA first and calls this script:

    python scripts/gpu_check.py OUT_DIR DEVICE [extra hp-analyze run options, e.g. --quick]

DEVICE ``cpu`` runs the script's own check without a GPU (both runs on the CPU). Each run's
printout goes to ``OUT_DIR/<accelerator|cpu>.log``.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path

import pandas as pd
import torch._dynamo  # noqa: F401  (Adam imports it at its first use: neither run pays it)

from sb3_hiddenparam.pipeline.cli import main as hp_analyze


def run(out: Path, device: str, extra: list[str]) -> None:
    """One ``hp-analyze run`` of the mountain car on ``device`` into ``out`` (its log beside)."""
    argv = ["run", "--env", "HP-MountainCar-v0", "--device", device, "--out", str(out)]
    log = out.with_suffix(".log")
    with (
        log.open("w") as stream,
        contextlib.redirect_stdout(stream),
        contextlib.redirect_stderr(stream),
    ):
        code = hp_analyze([*argv, "--no-progress", *extra])
    if code != 0:
        print("\n".join(log.read_text().splitlines()[-20:]))
        raise SystemExit(1)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("device")
    args, extra = parser.parse_known_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    folders = {"accelerator": args.device, "cpu": "cpu"}
    for folder, device in folders.items():
        run(args.out / folder, device, extra)
    accel = args.device if args.device != "cpu" else "cpu, as the accelerator"
    paths = {accel: args.out / "accelerator", "cpu": args.out / "cpu"}
    times = {
        d: pd.read_csv(f / "timings.csv").set_index("part")["seconds"] for d, f in paths.items()
    }
    table = pd.DataFrame({f"{d} (s)": t for d, t in times.items()})
    table["speed-up"] = table["cpu (s)"] / table[f"{accel} (s)"]
    print("\nStage times\n")
    print(table.round(2).to_markdown())
    results = {d: pd.read_csv(f / "results.csv") for d, f in paths.items()}
    last = {
        d: r[r["step"] == r["step"].max()].set_index("features")["mean"] for d, r in results.items()
    }
    compare = pd.DataFrame(last)
    compare["difference"] = compare[accel] - compare["cpu"]
    print("\nLast step (mean over the evaluation sets)\n")
    print(compare.round(3).to_markdown())
    return 0


if __name__ == "__main__":
    sys.exit(main())
