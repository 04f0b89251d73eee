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
    source = run.add_mutually_exclusive_group(required=True)
    _add_env_arguments(run, source)
    source.add_argument(
        "--data",
        metavar="FILE",
        help="run on recorded trajectories instead of an env: a saved TrajectoryDataset (e.g. "
        "from hp-analyze collect, or TrajectoryDataset.from_buffer(...).save(FILE)); its first "
        "trajectories train, the rest are held out (where the file says, else the evaluation "
        "sets' worth); what needs a simulator is skipped, and the report says so",
    )
    run.add_argument("--out", required=True, help="report folder to write")
    run.add_argument(
        "--device",
        default=None,
        help="where the models are fitted: auto (the default: CUDA when present, else the "
        "CPU), cpu, cuda or cuda:N (one that is not there is an error)",
    )
    run.add_argument(
        "--resume",
        action="store_true",
        help="continue the unfinished (e.g. killed) run in --out, which must have had the same "
        "settings: reuse its data and fitted models and resume the world-model fits from their "
        "checkpoints, to the same results as an uninterrupted run (with nothing to resume, a "
        "new run starts); without it, what an unfinished run left in --out is removed",
    )
    _add_no_progress(run)
    collect = commands.add_parser(
        "collect",
        help="collect a run's training data and evaluation sets (the seed plan of hp-analyze "
        "run) into one file, for hp-analyze run --data",
    )
    _add_env_arguments(collect, collect)
    collect.add_argument("--out", required=True, help="the TrajectoryDataset file to write")
    _add_no_progress(collect)
    explain = commands.add_parser(
        "explain",
        help="from a finished run's saved models: the structure and understanding stages "
        "(count, disentanglement, state effects, imagined trajectories, maps) into its folder, "
        "fitting only what is missing (the stateless models)",
    )
    explain.add_argument("run_dir", help="the report folder of a finished hp-analyze run")
    explain.add_argument(
        "--null",
        action="store_true",
        help="also the state effects with the hidden parameter held fixed: the run's stateful "
        "and a stateless model fitted on data with nothing to infer (what the memory gains "
        "without the parameter); writes state_effect_null*.csv",
    )
    explain.add_argument(
        "--null-value", type=float, default=None, help="the held value (default: the middle)"
    )
    explain.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=None,
        metavar="SEED",
        help="also the state effects pooled over stateful models of these seeds (each paired "
        "with the stateless model of its seed); writes state_effect_seeds*.csv",
    )
    _add_no_progress(explain)
    count = commands.add_parser(
        "count",
        help="how many hidden parameters, over configurations and training seeds: a run per "
        "configuration and seed (reused when finished, resumed when killed), then the tables",
    )
    count.add_argument("--out", required=True, help="folder of the runs (<out>/<name>/seed<s>)")
    source = count.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--configs",
        nargs="+",
        metavar="FILE",
        help='JSON files of configurations: name -> {"env": id, "env_kwargs": {...}, '
        '"settings": {...}} (e.g. experiments/count_configs.json)',
    )
    source.add_argument("--env", help="one configuration: this env id (with --env-kwargs, --set)")
    count.add_argument(
        "--only", nargs="+", default=None, metavar="NAME", help="the configurations to run"
    )
    count.add_argument("--name", default=None, help="--env's configuration name (default: its id)")
    _add_grid_arguments(count)
    mode = count.add_mutually_exclusive_group()
    mode.add_argument(
        "--recount",
        action="store_true",
        help="run nothing: count the finished runs again from their saved models",
    )
    mode.add_argument(
        "--summarize-only", action="store_true", help="run nothing: the tables of finished runs"
    )
    count.add_argument(
        "--csv", metavar="FILE", default=None, help="also write the count table there (CSV)"
    )
    count.add_argument(
        "--disentanglement-csv",
        metavar="FILE",
        default=None,
        help="also write the disentanglement table there (CSV, mean ± sd over the seeds)",
    )
    sweep = commands.add_parser(
        "sweep",
        help="runs over envs x settings x env kwargs x training seeds, as Ray tasks (local "
        "processes without Ray); finished cells are kept on a rerun; then the pooled table",
    )
    sweep.add_argument(
        "--out",
        required=True,
        help="the sweep's folder: <out>/<configuration>/seed<s> (ordinary run folders), "
        "cells.csv, pooled.csv, pooled.png",
    )
    source = sweep.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--env", nargs="+", metavar="ENV", help="env ids, each with every --grid combination"
    )
    source.add_argument(
        "--configs",
        nargs="+",
        metavar="FILE",
        help='JSON files of configurations: name -> {"env": id, "env_kwargs": {...}, '
        '"settings": {...}}, as hp-analyze count reads them',
    )
    _add_grid_arguments(sweep)
    for flag, what, example in (
        ("--grid", "a setting", "'n_epochs=[60,120]'"),
        ("--env-kwargs-grid", "an env kwarg", "'goal_velocity=[0,0.01]'"),
    ):
        sweep.add_argument(
            flag,
            nargs="*",
            action="extend",
            default=[],
            metavar="KEY=[V1,V2]",
            help=f"{what} and the JSON list of its values to try, e.g. {example}",
        )
    sweep.add_argument(
        "--auto", action="store_true", help="the automatic settings instead of the presets"
    )
    sweep.add_argument(
        "--address", default=None, help="an existing Ray cluster (default: a local Ray)"
    )
    sweep.add_argument(
        "--cpus-per-task", type=int, default=1, help="CPUs (torch threads) per cell (default 1)"
    )
    sweep.add_argument(
        "--max-workers", type=int, default=None, help="cells at once (default: CPUs / per task)"
    )
    sweep.add_argument(
        "--summarize-only", action="store_true", help="run nothing: pool the finished cells"
    )
    sweep.add_argument(
        "--pooled-csv",
        metavar="FILE",
        default=None,
        help="also write the pooled table there, rounded to 3 decimals (e.g. a docs Results table)",
    )
    sweep.add_argument(
        "--pooled-state-effects-csv",
        metavar="FILE",
        default=None,
        help="also write the pooled state effects over all held-out trajectories (group "
        "'all'; pooled_state_effects.csv has every group) there, rounded to 3 decimals",
    )
    sweep.add_argument(
        "--pooled-imagined-csv",
        metavar="FILE",
        default=None,
        help="also write the pooled imagined-vs-real check (pooled_imagined.csv) there, "
        "rounded to 3 decimals",
    )
    _add_no_progress(sweep)
    return parser


def _add_grid_arguments(parser: argparse.ArgumentParser) -> None:
    """What ``count`` and ``sweep`` share: --seeds, --quick, --env-kwargs, --set, --backend."""
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], metavar="SEED")
    parser.add_argument("--quick", action="store_true", help="tiny budget, for smoke tests")
    parser.add_argument("--env-kwargs", nargs="*", action="extend", default=[], metavar="KEY=VALUE")
    parser.add_argument("--set", nargs="*", action="extend", default=[], metavar="KEY=VALUE")
    parser.add_argument(
        "--backend",
        choices=("auto", "ray", "processes", "serial"),
        default="auto",
        help="how the runs run: Ray tasks (auto, when Ray is installed), local processes, or "
        "one after the other in this process",
    )


def _add_no_progress(parser: argparse.ArgumentParser) -> None:
    """--no-progress."""
    parser.add_argument("--no-progress", action="store_true", help="hide progress bars")


def _add_env_arguments(parser: argparse.ArgumentParser, env_group: Any) -> None:
    """The arguments that say what to collect from: --env (in ``env_group``), --hidden,
    --env-kwargs, --set, --seed, --quick."""
    env_group.add_argument(
        "--env",
        required=env_group is parser,
        help="Gymnasium env id, e.g. HP-MountainCar-v0, or module:EnvId (the module is imported "
        "first, e.g. my_package.envs:MyEnv-v0)",
    )
    parser.add_argument(
        "--hidden",
        nargs="*",
        action="extend",
        default=[],
        metavar="SPEC",
        help="give --env hidden parameters (any Gymnasium env, through gym_hp_envs.HiddenParams): "
        "NAME=uniform(LOW, HIGH[, scale])[@TARGET] or NAME=choice(V1, V2, ...)[@TARGET], e.g. "
        "'torso_mass=uniform(0.5, 2, scale)' on Hopper-v5 (a MuJoCo env: <body>_mass, "
        "<geom>_friction, <joint>_damping, <actuator>_gear, gravity; any other env: the "
        "attribute, e.g. 'm=uniform(0.5, 2)' on Pendulum-v1)",
    )
    parser.add_argument(
        "--policy",
        default=None,
        metavar="FILE",
        help="collect with an SB3 policy (a model.save(...) .zip, read without running code "
        "from it) instead of the sticky random actions",
    )
    parser.add_argument(
        "--policy-algorithm",
        default="PPO",
        metavar="ALGO",
        help="the algorithm that saved --policy (default PPO; SAC, TD3, A2C, DQN, ...)",
    )
    parser.add_argument(
        "--auto",
        action="store_true",
        help="choose the world models' sizes from the observation and action sizes and their "
        "training length by early stopping, instead of the env's preset (for a new env)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of everything (default 0)")
    parser.add_argument("--quick", action="store_true", help="tiny budget, for smoke tests")
    parser.add_argument(
        "--env-kwargs",
        nargs="*",
        action="extend",  # repeated, the pairs add up
        default=[],
        metavar="KEY=VALUE",
        help="env keyword arguments, values as JSON, e.g. "
        "hidden_param_values='{\"gravity_scale\": [0.5, 1.5]}'",
    )
    parser.add_argument(
        "--set",
        nargs="*",
        action="extend",
        default=[],
        metavar="KEY=VALUE",
        help="override pipeline settings (PipelineConfig fields, JSON values), e.g. "
        "n_epochs=200 decoder_sizes='[128, 128]' (repeated, the pairs add up)",
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``hp-analyze`` and ``python -m sb3_hiddenparam``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    commands = {"run": _run, "collect": _collect, "explain": _explain, "count": _count}
    command = {**commands, "sweep": _sweep}[args.command]
    try:
        return command(parser, args)
    except (ValueError, TypeError) as error:  # what the library says is wrong with the input
        print(f"hp-analyze: error: {error}", file=sys.stderr)
        return 2


def _config(parser: argparse.ArgumentParser, args: argparse.Namespace) -> Any:
    """The run's settings from --env (wrapped with --hidden) or --data, --env-kwargs, --set,
    --seed and --quick (a bad one is a usage error)."""
    from sb3_hiddenparam.pipeline.config import default_config
    from sb3_hiddenparam.pipeline.datasets import data_config

    env_kwargs, overrides = _kwargs_and_settings(parser, args)
    if getattr(args, "device", None) is not None:
        overrides["device"] = args.device
    if getattr(args, "data", None) is not None:
        if args.hidden or env_kwargs or args.policy:
            parser.error("--hidden, --env-kwargs and --policy go with --env: --data is recorded")
        try:
            return data_config(
                args.data, quick=args.quick, seed=args.seed, overrides=overrides, auto=args.auto
            )
        except (ValueError, TypeError) as error:
            parser.error(f"--data: {error}")
    _check_env_id(parser, args.env)
    if args.policy is not None:
        overrides.update(policy=args.policy, policy_algorithm=args.policy_algorithm)
    env_id = args.env
    if args.hidden:  # the env wrapped, as JSON kwargs that config.json keeps
        from gym_hp_envs.adapt import WRAPPED_ID, parse_hidden

        try:
            hidden = dict(parse_hidden(item) for item in args.hidden)
        except ValueError as error:
            parser.error(str(error))
        env_id, env_kwargs = WRAPPED_ID, {"env": args.env, "hidden": hidden, **env_kwargs}
    try:
        return default_config(
            env_id,
            quick=args.quick,
            seed=args.seed,
            env_kwargs=env_kwargs,
            overrides=overrides,
            auto=args.auto,
        )
    except (ValueError, TypeError) as error:
        parser.error(f"bad setting: {error}")


def _collect(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """``hp-analyze collect --env ID --out FILE``."""
    from sb3_hiddenparam.pipeline.datasets import save_collection

    config = _config(parser, args)
    start = time.perf_counter()
    n = save_collection(config, args.out, progress_bar=not args.no_progress)
    print(
        f"{n} trajectories ({config.n_train} for training, then the evaluation sets) written to "
        f"{args.out} in {time.perf_counter() - start:.0f} s; hp-analyze run --data {args.out} "
        "fits the models that hp-analyze run would fit on them"
    )
    return 0


def _run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """``hp-analyze run (--env ID | --data FILE) --out DIR``."""
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        parser.error(f"--out must be a folder, but {args.out!r} is a file")
    from sb3_hiddenparam.analysis.estimation import summary_table
    from sb3_hiddenparam.pipeline.report import env_label
    from sb3_hiddenparam.pipeline.run import run_pipeline

    config = _config(parser, args)
    start = time.perf_counter()
    result = run_pipeline(config, args.out, progress_bar=not args.no_progress, resume=args.resume)
    elapsed = time.perf_counter() - start
    print()
    if len(result.results):
        metrics = ", ".join(dict.fromkeys(result.results["metric"]))
        print(f"{env_label(config.to_dict())}: {metrics} (mean ± sd over seeds)")
        print(summary_table(result.summary).to_string())
    else:
        print(f"{env_label(config.to_dict())}: no varying hidden parameter, nothing to estimate")
    if result.structure is not None and len(result.structure.count):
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


def _kwargs_and_settings(
    parser: argparse.ArgumentParser, args: argparse.Namespace
) -> tuple[dict[str, Any], dict[str, Any]]:
    """``--env-kwargs`` and ``--set``, parsed (a bad pair is a usage error)."""
    try:
        return _parse_env_kwargs(args.env_kwargs), _parse_pairs(args.set, "--set")
    except argparse.ArgumentTypeError as error:
        parser.error(str(error))


def _check_env_id(parser: argparse.ArgumentParser, env_id: str) -> None:
    """A usage error unless ``env_id`` is registered (``module:EnvId`` imports the module
    that registers it first, as ``gymnasium.make`` does)."""
    import gymnasium as gym

    import gym_hp_envs  # noqa: F401  (registers the HP-* env ids)

    module, _, env_name = env_id.rpartition(":")
    try:
        if module:
            importlib.import_module(module)
        gym.spec(env_name)
    except (gym.error.Error, ModuleNotFoundError) as error:
        parser.error(f"unknown env id {env_id!r}: {error}")


def _explain(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """``hp-analyze explain RUN_DIR [--null] [--seeds ...]``."""
    import gym_hp_envs  # noqa: F401  (registers the HP-* env ids)
    from sb3_hiddenparam.pipeline.explain import explain_run

    if not Path(args.run_dir).is_dir():
        parser.error(f"run_dir must be the folder of a finished run, got {args.run_dir!r}")
    start = time.perf_counter()
    result = explain_run(
        args.run_dir,
        progress_bar=not args.no_progress,
        null=args.null,
        null_value=args.null_value,
        seeds=args.seeds,
    )
    overall = result.state_effects[result.state_effects["group"] == "all"]
    print(f"State effects of {result.state_effects.attrs.get('parameter')} (stateless / GRU):")
    print(overall.drop(columns="group").to_string(index=False, float_format="%.2f"))
    if "null" in result.checks:
        null = result.checks["null"]
        print(
            f"\nWith {null.attrs['parameter']} held at {null.attrs['held']:g} (the run's and the "
            "null ratio; a run ratio near its null ratio is the memory's, not the parameter's):"
        )
        print(null.to_string(float_format="%.2f"))
    if "seeds" in result.checks:
        seeds = result.checks["seeds"]
        print(f"\nPooled over the stateful model's seeds {seeds.attrs['seeds']}:")
        print(seeds.to_string(float_format="%.2f"))
    print(
        f"\nReport written to {args.run_dir}/ in {time.perf_counter() - start:.0f} s "
        "(report.md, report.html, state_effects.*, maps.*)"
    )
    return 0


def _count(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """``hp-analyze count --out DIR (--configs FILE | --env ID) [--seeds ...]``."""
    from sb3_hiddenparam.io import atomic_write_text
    from sb3_hiddenparam.pipeline.count_runs import count_configurations, load_configurations

    if args.configs is not None:
        try:
            configurations = load_configurations(*args.configs)
        except ValueError as error:
            parser.error(f"--configs: {error}")
        if args.env_kwargs or args.set or args.name:
            parser.error("--env-kwargs, --set and --name go with --env, not --configs")
    else:
        _check_env_id(parser, args.env)
        env_kwargs, settings = _kwargs_and_settings(parser, args)
        configurations = {
            args.name or args.env: {"env": args.env, "env_kwargs": env_kwargs, "settings": settings}
        }
    if args.only:
        unknown = sorted(set(args.only) - set(configurations))
        if unknown:
            parser.error(
                f"--only names no configuration {unknown}; there are {list(configurations)}"
            )
        configurations = {name: configurations[name] for name in args.only}
    for configuration in configurations.values():
        _check_env_id(parser, configuration["env"])
    tables = count_configurations(
        configurations,
        args.out,
        args.seeds,
        quick=args.quick,
        recount=args.recount,
        summarize_only=args.summarize_only,
        backend=args.backend,
    )
    for title, table in tables.items():
        print(f"\n## {title}\n")
        print(table.to_markdown())
    for path, title in ((args.csv, "count"), (args.disentanglement_csv, "disentanglement")):
        if path and title in tables:
            frame = tables[title].reset_index() if title == "count" else tables[title]
            frame = frame.rename(columns={"config": "configuration", "truth": "true"})
            atomic_write_text(path, frame.to_csv(index=False))
    return 0


def _sweep(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """``hp-analyze sweep (--env ID ... | --configs FILE ...) --out DIR [--grid ...]``."""
    from sb3_hiddenparam.pipeline.sweep import (
        grid_configurations,
        load_configurations,
        run_sweep,
        sweep_cells,
    )

    env_kwargs, settings = _kwargs_and_settings(parser, args)
    try:
        grid = _parse_pairs(args.grid, "--grid")
        env_kwargs_grid = _parse_pairs(args.env_kwargs_grid, "--env-kwargs-grid")
        if args.configs is not None:
            if env_kwargs or settings or grid or env_kwargs_grid:
                parser.error("--env-kwargs, --set and the grids go with --env, not --configs")
            configurations = load_configurations(*args.configs)
        else:
            configurations = grid_configurations(
                args.env,
                settings=settings,
                env_kwargs=env_kwargs,
                settings_grid=grid,
                env_kwargs_grid=env_kwargs_grid,
            )
        for configuration in configurations.values():
            _check_env_id(parser, configuration["env"])
        cells = sweep_cells(configurations, args.seeds, args.out, quick=args.quick, auto=args.auto)
        for cell in cells[: len(configurations)]:  # a bad setting stops here, not in every cell
            cell.config()
    except (argparse.ArgumentTypeError, ValueError, TypeError) as error:
        parser.error(str(error))
    result = run_sweep(
        cells,
        args.out,
        backend=args.backend,
        address=args.address,
        cpus_per_task=args.cpus_per_task,
        max_workers=args.max_workers,
        progress_bar=not args.no_progress,
        summarize_only=args.summarize_only,
    )
    status = result.cells["status"].value_counts()
    print("\nCells: " + ", ".join(f"{n} {what}" for what, n in status.items()))
    if len(result.pooled):
        shown = result.pooled.drop(columns=["env", "step"]).round(3)
        print(shown.to_string(index=False))
    from sb3_hiddenparam.io import atomic_write_text

    effects = result.state_effects
    overall = effects[effects["group"] == "all"].drop(columns="group")
    for path, table in (
        (args.pooled_csv, result.pooled),
        (args.pooled_state_effects_csv, overall),
        (args.pooled_imagined_csv, result.imagined),
    ):
        if path:
            atomic_write_text(path, table.round(3).to_csv(index=False))
    print(f"\nPooled table written to {Path(args.out) / 'pooled.csv'}")
    return 1 if (result.cells["status"] == "failed").any() else 0


if __name__ == "__main__":
    sys.exit(main())
