"""The docs' Results tables and figures, from finished runs of ``hp-analyze run``.

Each configuration of :data:`RUNS` is a run folder (``runs/<name>`` by default); the tables
gather what every run wrote (``results.csv``, ``state_effects.csv``, ...) into one CSV per
topic in ``docs/results/`` and copy each run's figures to ``docs/_static/results/``. The docs'
Results pages show those files, so a number is written once, and a rerun (``hp-analyze run``
again, then this script) updates the pages. Runs that are missing are left out (their old rows
stay only if ``--keep`` is given).

    python scripts/results.py                     # runs/<name> for every configuration
    python scripts/results.py --runs runs --only mountain_car
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from sb3_hiddenparam.pipeline.report import env_label

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
FIGURES = ROOT / "docs" / "_static" / "results"

#: configuration -> (its command's arguments after ``hp-analyze run``, a short description)
RUNS: dict[str, tuple[str, str]] = {
    "mountain_car": ("--env HP-MountainCar-v0", "gravity scale (3 values)"),
    "pusher": ("--env HP-Pusher-v0", "torque strength (3 values)"),
    "uav_payload": ("--env HP-UAV-v0", "payload mass (continuous)"),
    "uav_temperature": (
        "--env HP-UAV-v0 --env-kwargs hidden=ambient_temperature",
        "ambient temperature (continuous)",
    ),
    "uav_both": (
        '--env HP-UAV-v0 --env-kwargs \'hidden=["payload_mass", "ambient_temperature"]\'',
        "payload mass and temperature, both hidden",
    ),
    "uav_hover": ("--env HP-UAVHover-v0", "payload mass (5 values), hover task"),
    "puck_tow": ("--env HP-PuckTow-v0", "puck mass and table friction, both hidden"),
    "pendulum": ("--env HP-Pendulum-v0", "Pendulum-v1's mass and length, both hidden"),
    "cartpole": ("--env HP-CartPole-v0 --set horizon=10", "CartPole-v1's pole length"),
    "half_cheetah": ("--env HP-HalfCheetah-v0", "HalfCheetah-v5's floor friction (scaled)"),
    "hopper": (
        "--env HP-Hopper-v0 --env-kwargs terminate_when_unhealthy=false",
        "Hopper-v5's torso mass (scaled)",
    ),
    "half_cheetah_gear": (
        "--env HalfCheetah-v5 --hidden 'bthigh_gear=uniform(0.5, 2, scale)'",
        "HalfCheetah-v5's back-thigh motor gear (scaled)",
    ),
    "half_cheetah_gear_auto": (
        "--env HalfCheetah-v5 --hidden 'bthigh_gear=uniform(0.5, 2, scale)' --auto",
        "HalfCheetah-v5's back-thigh motor gear (scaled), automatic settings",
    ),
    "hopper_gear": (
        "--env Hopper-v5 --hidden 'thigh_joint_gear=uniform(0.5, 2, scale)' "
        "--env-kwargs terminate_when_unhealthy=false",
        "Hopper-v5's thigh motor gear (scaled)",
    ),
    "hopper_gear_auto": (
        "--env Hopper-v5 --hidden 'thigh_joint_gear=uniform(0.5, 2, scale)' "
        "--env-kwargs terminate_when_unhealthy=false --auto",
        "Hopper-v5's thigh motor gear (scaled), automatic settings",
    ),
    "pendulum_auto": (
        "--env HP-Pendulum-v0 --auto",
        "Pendulum-v1's mass and length, both hidden, automatic settings",
    ),
    "cartpole_auto": (
        "--env HP-CartPole-v0 --set horizon=10 --auto",
        "CartPole-v1's pole length, automatic settings",
    ),
    "half_cheetah_gears_auto": (
        "--env HalfCheetah-v5 --hidden 'bthigh_gear=uniform(0.5, 2, scale)' "
        "'fthigh_gear=uniform(0.5, 2, scale)' --auto",
        "HalfCheetah-v5's back- and front-thigh motor gears (scaled), automatic settings",
    ),
    "pendulum_length_gravity_auto": (
        "--env Pendulum-v1 --hidden 'length=uniform(0.5, 1.5)@l' 'gravity=uniform(5, 15)@g' --auto",
        "Pendulum-v1's length and gravity, both hidden, automatic settings",
    ),
    "pendulum_length_auto": (
        "--env Pendulum-v1 --hidden 'length=uniform(0.5, 1.5)@l' --auto",
        "Pendulum-v1's length alone, automatic settings (the PPO study's second task)",
    ),
    "mountain_car_continuous_power_auto": (
        "--env MountainCarContinuous-v0 --hidden 'power=uniform(0.5, 2, scale)' --auto",
        "MountainCarContinuous-v0's engine power (scaled), automatic settings",
    ),
}
#: The estimation table's steps (besides the last).
STEPS = (1, 5, 10, 20)
#: The runs whose whole report.md becomes a Results page (``docs/results/report_<name>.md``).
REPORTS = ("mountain_car",)
#: The figures copied for every run: its estimation figure (the one it wrote), its state effects.
RUN_FIGURES = ("accuracy.png", "error.png", "estimation.png", "state_effects.png")
#: The runs whose other understanding figures (imagined trajectories, maps) are copied.
UNDERSTANDING_RUNS = ("mountain_car",)
UNDERSTANDING_FIGURES = ("imagined.png", "maps.png")


def estimation_rows(name: str, run: Path, meta: dict) -> pd.DataFrame:
    """The estimation at a few steps and the last one: mean and sd over the evaluation sets."""
    summary = pd.read_csv(run / "results.csv")
    if summary.empty:
        return summary
    last = int(summary["step"].max())
    chosen = summary[summary["step"].isin([*STEPS, last])].copy()
    chosen["cell"] = [
        f"{m:.3f} ± {0.0 if pd.isna(s) else s:.3f}"
        for m, s in zip(chosen["mean"], chosen["std"], strict=True)
    ]
    chosen["column"] = [f"step {s}" if s != last else "last step" for s in chosen["step"]]
    wide = chosen.pivot_table(
        index=["parameter", "metric", "features"], columns="column", values="cell", aggfunc="first"
    )
    wide = wide[[f"step {s}" for s in STEPS if s < last] + ["last step"]].reset_index()
    floor = meta.get("probe_floor", {})
    wide.insert(0, "run", name)
    wide["last"] = last
    wide["probe"] = meta["config"]["probe"]
    wide["probe floor"] = wide["parameter"].map(lambda p: round(floor.get(p, float("nan")), 3))
    # the scores first, after what they are of; what they measure at the end
    scores = [c for c in wide.columns if c.startswith("step ") or c == "last step"]
    return wide[["run", "parameter", "features", *scores, "metric", "last", "probe", "probe floor"]]


def state_effect_rows(name: str, run: Path, meta: dict) -> pd.DataFrame:
    """The state-effect ratio of every variable (all trajectories), with its interval."""
    table = pd.read_csv(run / "state_effects.csv")
    table = table[table["group"] == "all"].drop(columns="group")
    table.insert(0, "run", name)
    table["stateful model"] = meta["config"]["state_effect_model"]
    return table.round(3)


#: The variables per run of the by-value table: those with the highest overall ratio.
BY_VALUE_VARIABLES = 2


def state_effect_value_rows(name: str, run: Path, meta: dict) -> pd.DataFrame:
    """The state-effect ratio per value (or value bin) of the hidden parameters, for the
    run's :data:`BY_VALUE_VARIABLES` variables with the highest overall ratio."""
    table = pd.read_csv(run / "state_effects.csv", dtype={"group": str})
    overall = table[table["group"] == "all"].nlargest(BY_VALUE_VARIABLES, "ratio")["variable"]
    rows = table[table["variable"].isin(overall) & (table["group"] != "all")]
    rows = rows.sort_values("variable", key=lambda v: v.map(list(overall).index), kind="stable")
    rows.insert(0, "run", name)
    return rows.round(3)


def imagined_rows(name: str, run: Path, meta: dict) -> pd.DataFrame:
    """The imagined-vs-real check's summary."""
    keep = [
        "parameter",
        "variable",
        "n_draws",
        "fraction_closer",
        "fraction_draws_all_closer",
        "mean_matching_error",
        "mean_farthest_error",
        "mean_real_separation",
        "spearman_mean",
        "spearman_median",
    ]
    table = pd.read_csv(run / "imagined_summary.csv")[keep]
    table.insert(0, "run", name)
    return table.round(3)


def map_rows(name: str, run: Path, meta: dict) -> pd.DataFrame:
    """The maps' scores on the map, one column per (score, step)."""
    scores = pd.read_csv(run / "maps_scores.csv")
    scores = scores[scores["space"] == "map"]
    wide = scores.pivot_table(
        index=["parameter", "features"], columns=["score_name", "step"], values="score"
    )
    wide.columns = [f"{score} step {step}" for score, step in wide.columns]
    wide = wide.reset_index()
    wide.insert(0, "run", name)
    return wide.round(3)


def count_rows(name: str, run: Path, meta: dict) -> pd.DataFrame:
    """How many hidden parameters each feature set shows, against the number the env varies."""
    table = pd.read_csv(run / "count.csv")
    table.insert(0, "run", name)
    table.insert(2, "true count", len(meta.get("tasks") or {}))
    return table.round(2)


def disentanglement_rows(name: str, run: Path, meta: dict) -> pd.DataFrame:
    """The disentanglement scores of the three feature sets."""
    path = run / "disentanglement.csv"
    table = pd.read_csv(path) if path.stat().st_size > 1 else pd.DataFrame()
    if table.empty:
        return table
    table.insert(0, "run", name)
    return table.round(3)


def parameter_value_rows(name: str, run: Path, meta: dict) -> pd.DataFrame:
    """What knowing the hidden parameters is worth to the one-step loss: the ``all`` row and
    the three variables with the largest oracle gain."""
    table = pd.read_csv(run / "parameter_value.csv")
    overall = table[table["variable"] == "all"]
    top = table[table["variable"] != "all"].nlargest(3, "oracle_gain")
    rows = pd.concat([overall, top], ignore_index=True)
    rows.insert(0, "run", name)
    return rows.round(3)


#: The runs of standard Gymnasium envs given hidden parameters (``gym_hp_envs.adapt``).
STANDARD = (
    "pendulum",
    "cartpole",
    "half_cheetah",
    "hopper",
    "half_cheetah_gear",
    "half_cheetah_gear_auto",
    "hopper_gear",
    "hopper_gear_auto",
    "pendulum_auto",
    "cartpole_auto",
    "half_cheetah_gears_auto",
    "pendulum_length_gravity_auto",
    "pendulum_length_auto",
    "mountain_car_continuous_power_auto",
)


def standard_env_rows(name: str, run: Path, meta: dict) -> pd.DataFrame:
    """A standard env's run in one row per parameter: its prior, its oracle gain (told alone
    where there are several), the three feature sets at the last step, fit time, settings."""
    if name not in STANDARD:
        return pd.DataFrame()
    summary = pd.read_csv(run / "results.csv")
    last = summary[summary["step"] == summary["step"].max()]
    joint = pd.read_csv(run / "parameter_value.csv").set_index("variable")
    gains_file = run / "parameter_gains.csv"
    alone = pd.read_csv(gains_file).set_index("parameter") if gains_file.is_file() else None
    config, rows = meta["config"], []
    for parameter, task in (meta.get("tasks") or {}).items():
        scores = last[last["parameter"] == parameter].set_index("features")
        gain = (
            joint.loc["all", "oracle_gain"]
            if alone is None
            else alone.loc[parameter, "oracle_gain"]
        )
        prior = (
            f"U[{task['low']:g}, {task['high']:g}]"
            if task["kind"] == "regression"
            else "{" + ", ".join(f"{c:g}" for c in task["classes"]) + "}"
        )
        rows.append(
            {
                "run": name,
                "env": env_label(config),
                "parameter": parameter,
                "prior": prior,
                "oracle gain": round(float(gain), 2),
                **{
                    f: f"{scores.loc[f, 'mean']:.3f} ± {scores.loc[f, 'std']:.3f}"
                    for f in scores.index
                },
                "metric": scores["metric"].iloc[0],
                "last step": int(summary["step"].max()),
                "fit s": round(float(meta["timings_s"]["fit_world_models"]), 0),
                "settings": f"hidden {config['hidden_size']}, decoder "
                f"{tuple(config['decoder_sizes'])}, {config['n_epochs']} epochs, horizon "
                f"{config['horizon']}"
                + (f", patience {config['patience']}" if config.get("patience") else ""),
            }
        )
    return pd.DataFrame(rows)


def time_rows(name: str, run: Path, meta: dict) -> pd.DataFrame:
    """Seconds per stage of the run (``config.json``'s timings)."""
    timings = dict(meta["timings_s"])
    timings.update({f"explain: {k}": v for k, v in meta.get("explain_timings_s", {}).items()})
    return pd.DataFrame([{"run": name, **{k: round(v, 1) for k, v in timings.items()}}])


#: topic -> what makes its rows from one run (the CSV is ``docs/results/<topic>.csv``)
TOPICS = {
    "estimation": estimation_rows,
    "state_effects": state_effect_rows,
    "state_effects_by_value": state_effect_value_rows,
    "imagined": imagined_rows,
    "maps": map_rows,
    "count": count_rows,
    "disentanglement": disentanglement_rows,
    "parameter_value": parameter_value_rows,
    "standard_envs": standard_env_rows,
    "run_times": time_rows,
}


#: topic -> the run file its rows come from (runs with one parameter of several do not
#: draw the imagined trajectories)
TOPIC_FILES = {
    "estimation": "results.csv",
    "state_effects": "state_effects.csv",
    "state_effects_by_value": "state_effects.csv",
    "imagined": "imagined_summary.csv",
    "maps": "maps_scores.csv",
    "count": "count.csv",
    "disentanglement": "disentanglement.csv",
    "parameter_value": "parameter_value.csv",
    "standard_envs": "parameter_value.csv",
}


def runs_table(names: Sequence[str], runs: Path) -> pd.DataFrame:
    """The configurations: the command of each and what its run recorded."""
    rows = []
    for name in names:
        meta = json.loads((runs / name / "config.json").read_text())
        config, versions = meta["config"], meta["versions"]
        rows.append(
            {
                "run": name,
                "hidden parameters": RUNS[name][1],
                "command": f"hp-analyze run {RUNS[name][0]} --out runs/{name}",
                "trajectories": meta["data"]["n_trajectories"],
                "horizon": config["horizon"],
                "epochs": config["n_epochs"],
                "seed": config["seed"],
                "sb3-hiddenparam": versions["sb3-hiddenparam"],
                "torch": versions["torch"],
            }
        )
    return pd.DataFrame(rows)


def report_page(name: str, run: Path) -> str:
    """A run's report.md as a docs page: its figures from ``_static/results``, its title
    saying which run it is."""
    text = (run / "report.md").read_text()
    image = r"!\[([^\]]*)\]\(([\w.\-]+\.png)\)"
    figure = (
        rf"```{{figure}} ../_static/results/{name}_\2\n:alt: \1\n:width: 100%\n\n"
        r"The run's \1 figure (`\2`), as the run drew it.\n```"
    )
    text = re.sub(image, figure, text)
    title, _, body = text.partition("\n")
    return (
        f"{title} (the run `{name}`)\n\n"
        f"The report.md that `hp-analyze run {RUNS[name][0]} --out runs/{name}` wrote, as it "
        "wrote it (`scripts/results.py` copies it here).\n" + body
    )


def _write_text(path: Path, text: str) -> None:
    """Write a file atomically (a temporary file, then a rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    tmp.replace(path)


def _write_csv(path: Path, table: pd.DataFrame) -> None:
    """Write a table atomically (a temporary file, then a rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    table.to_csv(tmp, index=False)
    tmp.replace(path)


def _is_quick(run: Path) -> bool:
    """Whether the run in ``run`` was made with ``--quick``."""
    return bool(json.loads((run / "config.json").read_text())["config"].get("quick", False))


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=Path, default=ROOT / "runs", help="the runs' parent folder")
    parser.add_argument("--only", nargs="+", choices=list(RUNS), default=list(RUNS))
    parser.add_argument(
        "--keep", action="store_true", help="keep the rows of configurations not rerun"
    )
    parser.add_argument(
        "--allow-quick",
        action="store_true",
        help="take --quick runs too (a smoke test: their numbers mean nothing)",
    )
    args = parser.parse_args(argv)
    found = [n for n in args.only if (args.runs / n / "config.json").is_file()]
    quick = [n for n in found if _is_quick(args.runs / n)]
    if quick and not args.allow_quick:
        parser.error(f"the runs {quick} were made with --quick; rerun them at full scale")
    missing = sorted(set(args.only) - set(found))
    if missing:
        print(f"no finished run for {missing} in {args.runs}", file=sys.stderr)
    if not found:
        return 1
    tables = {"runs": runs_table(found, args.runs)}
    for topic, rows in TOPICS.items():
        parts = [
            rows(n, args.runs / n, json.loads((args.runs / n / "config.json").read_text()))
            for n in found
            if (args.runs / n / TOPIC_FILES.get(topic, "config.json")).is_file()
        ]  # a run without a topic's file did not draw it (the report says why)
        parts = [p for p in parts if not p.empty]
        tables[topic] = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()
    for topic, table in tables.items():
        path = RESULTS / f"{topic}.csv"
        if args.keep and path.is_file():
            old = pd.read_csv(path)
            table = pd.concat([old[~old["run"].isin(found)], table], ignore_index=True)
            order = {name: i for i, name in enumerate(RUNS)}
            table = table.sort_values("run", key=lambda c: c.map(order), kind="stable")
        _write_csv(path, table)
    for name in found:
        if name in REPORTS:
            _write_text(RESULTS / f"report_{name}.md", report_page(name, args.runs / name))
        figures = RUN_FIGURES + (UNDERSTANDING_FIGURES if name in UNDERSTANDING_RUNS else ())
        for figure in figures:
            source = args.runs / name / figure
            if source.is_file():
                FIGURES.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(source, FIGURES / f"{name}_{figure}")
    print(f"wrote {len(tables)} tables for {found} into {RESULTS}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
