"""hp-analyze: run the paper's pipeline on an env and write a report folder."""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any


def _parse_pairs(items: Sequence[str], flag: str) -> dict[str, Any]:
    """``key=value`` pairs; values are parsed as JSON when they can be, else kept as strings."""
    kwargs: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise argparse.ArgumentTypeError(
                f"{flag} takes key=value pairs (JSON values), got {item!r}"
            )
        try:
            kwargs[key] = json.loads(value)
        except json.JSONDecodeError:
            kwargs[key] = value
    return kwargs


def _parse_env_kwargs(items: Sequence[str]) -> dict[str, Any]:
    """``--env-kwargs`` pairs (see :func:`_parse_pairs`)."""
    return _parse_pairs(items, "--env-kwargs")


def build_parser() -> argparse.ArgumentParser:
    """The ``hp-analyze`` argument parser."""
    parser = argparse.ArgumentParser(
        prog="hp-analyze",
        description="Learn and evaluate hidden-parameter features (Reale & Russell) on an env.",
    )
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser(
        "run", help="collect data, fit both world models and the embedder, evaluate, report"
    )
    run.add_argument("--env", required=True, help="Gymnasium env id, e.g. HP-MountainCar-v0")
    run.add_argument("--out", required=True, help="report folder to write")
    run.add_argument("--seed", type=int, default=0, help="seed of everything (default 0)")
    run.add_argument("--quick", action="store_true", help="tiny budget, for smoke tests")
    run.add_argument(
        "--env-kwargs",
        nargs="*",
        action="extend",  # repeated, the pairs add up
        default=[],
        metavar="KEY=VALUE",
        help="env keyword arguments, values as JSON, e.g. "
        "hidden_param_values='{\"gravity_scale\": [0.5, 1.5]}'",
    )
    run.add_argument(
        "--set",
        nargs="*",
        action="extend",
        default=[],
        metavar="KEY=VALUE",
        help="override pipeline settings (PipelineConfig fields, JSON values), e.g. "
        "n_epochs=200 decoder_sizes='[128, 128]' (repeated, the pairs add up)",
    )
    run.add_argument(
        "--resume",
        action="store_true",
        help="continue the unfinished (e.g. killed) run in --out, which must have had the same "
        "settings: reuse its data and fitted models and resume the world-model fits from their "
        "checkpoints, to the same results as an uninterrupted run (with nothing to resume, a "
        "new run starts); without it, what an unfinished run left in --out is removed",
    )
    run.add_argument("--no-progress", action="store_true", help="hide progress bars")
    explain = commands.add_parser(
        "explain",
        help="from a finished run's saved models: state effects, imagined trajectories and maps "
        "into its report folder (fits only what is missing: the stateless models)",
    )
    explain.add_argument("run_dir", help="the report folder of a finished hp-analyze run")
    explain.add_argument("--no-progress", action="store_true", help="hide progress bars")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``hp-analyze`` and ``python -m sb3_hiddenparam``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "explain":
        return _explain(parser, args)
    try:
        env_kwargs = _parse_env_kwargs(args.env_kwargs)
        overrides = _parse_pairs(args.set, "--set")
    except argparse.ArgumentTypeError as error:
        parser.error(str(error))
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        parser.error(f"--out must be a folder, but {args.out!r} is a file")
    import gymnasium as gym

    import gym_hp_envs  # noqa: F401  (registers the HP-* env ids)
    from sb3_hiddenparam.pipeline import default_config, run_pipeline
    from sb3_hiddenparam.report import summary_table

    module, _, env_name = args.env.rpartition(":")
    try:
        if module:  # "module:EnvId", as gymnasium.make: import the module that registers it
            importlib.import_module(module)
        gym.spec(env_name)
    except (gym.error.Error, ModuleNotFoundError) as error:
        parser.error(f"unknown env id {args.env!r}: {error}")
    try:
        config = default_config(
            args.env, quick=args.quick, seed=args.seed, env_kwargs=env_kwargs, overrides=overrides
        )
    except (ValueError, TypeError) as error:
        parser.error(f"bad setting: {error}")
    start = time.perf_counter()
    try:
        result = run_pipeline(
            config, args.out, progress_bar=not args.no_progress, resume=args.resume
        )
    except (ValueError, TypeError) as error:
        print(f"hp-analyze: error: {error}", file=sys.stderr)
        return 2
    elapsed = time.perf_counter() - start
    print()
    if len(result.results):
        metrics = ", ".join(dict.fromkeys(result.results["metric"]))
        print(f"{config.env_id}: {metrics} (mean ± sd over seeds)")
        print(summary_table(result.summary).to_string())
    else:
        print(f"{config.env_id}: no varying hidden parameter, nothing to estimate")
    if result.structure is not None:
        counts = result.structure.count.set_index("features")["count"]
        print(
            "Hidden parameters counted from the features (no label): "
            + ", ".join(f"{name} {int(n)}" for name, n in counts.items())
        )
    resumed = {stage: how for stage, how in result.stages.items() if how in ("resumed", "reused")}
    if resumed:
        print("\nResumed: " + ", ".join(f"{stage} {how}" for stage, how in resumed.items()))
    print(
        f"\nReport written to {result.out_dir}/ in {elapsed:.0f} s "
        "(report.md, results.csv, figure, models/)"
    )
    return 0


def _explain(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """``hp-analyze explain RUN_DIR``."""
    import gym_hp_envs  # noqa: F401  (registers the HP-* env ids)
    from sb3_hiddenparam.explain import explain_run

    if not Path(args.run_dir).is_dir():
        parser.error(f"run_dir must be the folder of a finished run, got {args.run_dir!r}")
    start = time.perf_counter()
    try:
        result = explain_run(args.run_dir, progress_bar=not args.no_progress)
    except (ValueError, TypeError) as error:
        print(f"hp-analyze: error: {error}", file=sys.stderr)
        return 2
    overall = result.state_effects[result.state_effects["group"] == "all"]
    print(f"State effects of {result.state_effects.attrs.get('parameter')} (stateless / GRU):")
    print(overall.drop(columns="group").to_string(index=False, float_format="%.2f"))
    print(
        f"\nReport written to {args.run_dir}/ in {time.perf_counter() - start:.0f} s "
        "(report.md, report.html, state_effects.*, maps.*)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
