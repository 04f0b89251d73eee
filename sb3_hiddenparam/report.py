"""Report writing: seaborn figures, summary tables and report.md."""

from __future__ import annotations

import base64
import html
import json
import platform
import re
from collections.abc import Mapping, Sequence
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # reports are written headless
import matplotlib.pyplot as plt
import pandas as pd
import seaborn as sns

from sb3_hiddenparam.analysis.probe import FEATURE_SETS
from sb3_hiddenparam.io import atomic_write_text, save_figure

_PACKAGES = (
    "sb3-hiddenparam",
    "torch",
    "gymnasium",
    "stable-baselines3",
    "numpy",
    "pandas",
    "scikit-learn",
    "seaborn",
    "safetensors",
    "mujoco",
)


def package_versions() -> dict[str, str]:
    """Versions of Python and of the packages that shape the results."""
    versions = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            versions[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def estimation_figure_name(tasks: Mapping[str, Mapping[str, Any]]) -> str:
    """
    The estimation figure's file name: ``accuracy.png`` or ``error.png`` for one parameter
    (as before several parameters), ``estimation.png`` for several (one panel each).

    :param tasks: ``{parameter: task}`` of :func:`~sb3_hiddenparam.analysis.probe.parameter_tasks`
    """
    if len(tasks) == 1:
        (task,) = tasks.values()
        return "accuracy.png" if task["kind"] == "classification" else "error.png"
    return "estimation.png"


def plot_estimation(
    results: pd.DataFrame,
    tasks: Mapping[str, Mapping[str, Any]],
    out_dir: Path,
    *,
    title: str = "",
    probe: str = "knn",
) -> Path:
    """
    Per hidden parameter, one panel of three curves (one per feature set) of the per-step
    probe score, mean over seeds with a one-standard-deviation band; chance level marked for
    classification.

    :param results: per-seed results of ``evaluate_hidden_param_estimation``
    :param tasks: ``{parameter: task}`` from ``parameter_tasks`` (at least one)
    :param out_dir: folder for the figure (:func:`estimation_figure_name`)
    :param title: figure title
    :param probe: the probe that gave the scores (``"knn"`` or ``"linear"``), for the labels
    :return: the PNG path
    """
    if not tasks:
        raise ValueError("tasks must name at least one hidden parameter to plot")
    sns.set_theme(style="whitegrid", context="notebook")
    fig, axes = plt.subplots(1, len(tasks), figsize=(7 * len(tasks), 4.5), squeeze=False)
    n_seeds = results["seed"].nunique()
    label = {"knn": "kNN", "linear": "linear probe"}[probe]
    for ax, (name, task) in zip(axes[0], tasks.items(), strict=True):
        part = results[results["parameter"] == name] if "parameter" in results else results
        sns.lineplot(
            data=part,
            x="step",
            y="value",
            hue="features",
            hue_order=[f for f in FEATURE_SETS if f in set(part["features"])],
            errorbar="sd",
            ax=ax,
        )
        if task["kind"] == "classification":
            chance = 1.0 / len(task["classes"])
            ax.axhline(
                chance, color="grey", linestyle="--", linewidth=1, label=f"chance ({chance:.2f})"
            )
            ax.set_ylabel(f"{label} accuracy")
            ax.set_ylim(0, 1.02)
        else:
            ax.set_ylabel(f"{label} mean absolute error / prior range")
            ax.set_ylim(bottom=0)
        ax.set_xlabel("time step (transitions observed)")
        head = title if len(tasks) == 1 else f"{title}: {name}" if title else name
        ax.set_title(f"{head} (mean ± sd over {n_seeds} seeds)")
        ax.legend(loc="best")
    fig.tight_layout()
    path = out_dir / estimation_figure_name(tasks)
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    return path


def summary_table(summary: pd.DataFrame, steps: list[int] | None = None) -> pd.DataFrame:
    """
    A wide table ``mean ± std`` with one row per feature set (per parameter and feature set,
    for several parameters) and one column per chosen step.

    :param summary: from ``summarize_estimation``
    :param steps: steps to show (default: 0, 1, 5, 10, 20 and the last)
    """
    last = int(summary["step"].max()) if len(summary) else 0
    if steps is None:
        steps = sorted({s for s in (0, 1, 5, 10, 20, last) if s <= last})
    chosen = summary[summary["step"].isin(steps)].copy()
    chosen["cell"] = [
        f"{m:.3f} ± {0 if pd.isna(sd) else sd:.3f}"
        for m, sd in zip(chosen["mean"], chosen["std"], strict=True)
    ]
    several = "parameter" in chosen and chosen["parameter"].nunique() > 1
    index = ["parameter", "features"] if several else "features"
    table = chosen.pivot(index=index, columns="step", values="cell")
    order = {name: i for i, name in enumerate(FEATURE_SETS)}
    if several:
        first = {name: i for i, name in enumerate(dict.fromkeys(chosen["parameter"]))}
        table = table.sort_index(
            key=lambda c: c.map(first) if c.name == "parameter" else c.map(order)
        )
    else:
        table = table.reindex([f for f in FEATURE_SETS if f in table.index])
    table.columns = [f"step {c}" for c in table.columns]
    return table


def write_report(
    path: Path,
    summary: pd.DataFrame,
    meta: Mapping[str, Any],
    history: pd.DataFrame,
    figure_name: str,
    *,
    extra: Sequence[str] = (),
) -> None:
    """
    Write ``report.md``: the numbers, the settings, the seed, timings and package versions.

    :param path: destination
    :param summary: from ``summarize_estimation``
    :param meta: ``config``, ``timings_s``, ``tasks`` (``{parameter: task}``; a run of 0.1
        has ``parameter`` and ``task`` instead), ``versions``, ``data`` and optionally
        ``stages`` (what each stage did, from ``PipelineResult.stages``)
    :param history: world-model training history (with a ``model`` column)
    :param figure_name: the estimation figure's file name in the same folder (not shown
        when the env has no varying parameter)
    :param extra: Markdown lines after the results (the understanding stage's sections)
    """
    config = meta["config"]
    tasks = report_tasks(meta)
    lines = [
        f"# Hidden-parameter analysis: {config['env_id']}",
        "",
        *_results_lines(summary, tasks, config, figure_name, meta.get("probe_floor", {})),
    ]
    last_epochs = history.groupby("model").tail(1).set_index("model")
    lines += [*extra]
    timings = dict(meta["timings_s"])
    timings.update({f"structure: {k}": v for k, v in meta.get("structure_timings_s", {}).items()})
    timings.update({f"explain: {k}": v for k, v in meta.get("explain_timings_s", {}).items()})
    lines += [
        "## Training",
        "",
        last_epochs.drop(columns=["epoch"]).to_markdown(floatfmt=".4f", missingval="—"),
        "",
        "## Timings (seconds)",
        "",
        pd.Series(timings).round(2).to_frame("seconds").to_markdown(),
        "",
        *_resumed_lines(meta.get("stages", {})),
        "## Settings",
        "",
        f"Seed: {config['seed']}. Data: {meta['data']['n_trajectories']} trajectories, mean "
        f"length {meta['data']['mean_length']:.1f} transitions.",
        "",
        "```json",
        json.dumps(config, indent=2),
        "```",
        "",
        "## Package versions",
        "",
        pd.Series(meta["versions"]).to_frame("version").to_markdown(),
        "",
    ]
    atomic_write_text(path, "\n".join(lines))


def report_tasks(meta: Mapping[str, Any]) -> dict[str, Any]:
    """
    ``{parameter: task}`` of a run's ``config.json``: its ``tasks``, or, for a run of 0.1
    (one parameter), its ``parameter`` and ``task``.
    """
    if "tasks" in meta:
        return dict(meta["tasks"])
    return {meta["parameter"]: meta["task"]}


def _results_lines(
    summary: pd.DataFrame,
    tasks: Mapping[str, Mapping[str, Any]],
    config: Mapping[str, Any],
    figure_name: str,
    floor: Mapping[str, float],
) -> list[str]:
    """The estimation part of the report: what was measured, the figure, the tables."""
    if not tasks:
        return [
            "No hidden parameter varies in this env (its `info['hidden_params']` is empty): "
            "there is nothing to estimate. The features were learnt all the same; the count "
            "below says how many varying parameters they show.",
            "",
        ]
    linear = config.get("probe", "knn") == "linear"
    several = len(tasks) > 1
    probe = (
        "linear probe (ridge regression, rounded to the nearest value for a discrete parameter; "
        "not the paper's"
        + (
            ": the default with several parameters, where the paper's kNN cannot read each "
            "one from 30 labels, see 'Both probes')"
            if several
            else ")"
        )
        if linear
        else f"k={config['n_neighbors']} nearest-neighbour probe"
    ) + (
        f" on {config['n_labelled']} labelled / {config['n_test']} test trajectories, mean ± "
        f"sd over {config['n_eval_seeds']} evaluation seeds, each with fresh trajectories"
    )
    names = ", ".join(f"**{name}** ({task['kind']})" for name, task in tasks.items())
    lines = [
        f"Hidden parameter{'s' if several else ''} {names}; accuracy (discrete) or "
        f"normalised MAE (continuous) of a {probe}."
        + (
            " One world model and one embedder for all of them, fitted without labels."
            if several
            else ""
        ),
        "",
        f"![estimation]({figure_name})",
        "",
    ]
    for name, task in tasks.items():
        part = summary[summary["parameter"] == name] if "parameter" in summary else summary
        last = int(part["step"].max())
        lines += [f"## Results: {name}" if several else "## Results", ""]
        lines += [summary_table(part).to_markdown(), "", f"Last step ({last}):", ""]
        final = part[part["step"] == last].set_index("features")
        for feature_set in FEATURE_SETS:
            if feature_set in final.index:
                row = final.loc[feature_set]
                sd = 0 if pd.isna(row["std"]) else row["std"]
                lines.append(
                    f"- {feature_set}: {row['mean']:.3f} ± {sd:.3f} "
                    f"(min {row['min']:.3f}, max {row['max']:.3f})"
                )
        if task["kind"] == "classification":
            lines.append(f"- chance: {1 / len(task['classes']):.3f}")
        if name in floor:
            lines.append(
                f"- the probe's best (its score with the true values of every parameter as "
                f"features: `probe_floor`): {floor[name]:.3f}"
            )
        lines.append("")
    return lines


#: How the report names the probes.
PROBE_LABELS = {"knn": "kNN", "linear": "linear"}


def probe_comparison_lines(table: pd.DataFrame, run_probe: str) -> list[str]:
    """
    The report's section on both probes (a run with several parameters): the last step's
    scores of the run's probe and of the other one, on the same features, labelled and test
    trajectories, with each probe's floor.

    :param table: from :func:`~sb3_hiddenparam.analysis.probe.compare_probes`
    :param run_probe: the run's probe (the one of the figures and the tables above)
    :return: Markdown lines
    """
    probes = list(dict.fromkeys(table["probe"]))
    cells = table.assign(
        score=[
            f"{m:.3f} ± {0 if pd.isna(sd) else sd:.3f}"
            for m, sd in zip(table["mean"], table["std"], strict=True)
        ],
        probe=table["probe"].map(PROBE_LABELS),
    )
    wide = cells.pivot_table(
        index=["parameter", "features"],
        columns="probe",
        values="score",
        aggfunc="first",
        sort=False,
    )[[PROBE_LABELS[probe] for probe in probes]]
    floors = (
        cells.drop_duplicates(["parameter", "probe"])
        .pivot_table(index="parameter", columns="probe", values="floor", sort=False)
        .round(3)[[PROBE_LABELS[probe] for probe in probes]]
    )
    step = int(table["step"].max())
    return [
        "## Both probes",
        "",
        f"The same features, labelled and test trajectories scored by both probes at the last "
        f"step ({step}), mean ± sd over the evaluation seeds; this run's probe is the "
        f"{PROBE_LABELS[run_probe]}. With several parameters the kNN's neighbours must be close "
        "in all of them, which few labels rarely are, and the parameter that moves the features "
        "most chooses them: even perfect features leave it the floor below; the linear probe "
        "reads each parameter along its own direction (beyond the paper; "
        "`probe_comparison.csv`).",
        "",
        wide.reset_index().to_markdown(index=False),
        "",
        "Floor (each probe's score with the true values of every parameter as features, "
        "`probe_floor`):",
        "",
        floors.to_markdown(),
        "",
    ]


def _resumed_lines(stages: dict[str, str]) -> list[str]:
    """A note on the stages a resumed run took over (none for an uninterrupted run)."""
    taken = [f"{stage} {how}" for stage, how in stages.items() if how in ("resumed", "reused")]
    if not taken:
        return []
    return [
        f"Resumed run ({', '.join(taken)}); the timings count only this run's part.",
        "",
    ]


_HTML_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 70rem; margin: 2rem auto; padding: 0 1rem;
       line-height: 1.45; color: #222; }
table { border-collapse: collapse; margin: 1rem 0; font-size: 0.9rem; }
th, td { border: 1px solid #ccc; padding: 0.25rem 0.5rem; text-align: right; }
th:first-child, td:first-child { text-align: left; }
img { max-width: 100%; }
pre { background: #f5f5f5; padding: 0.75rem; overflow-x: auto; }
"""


def write_html_report(markdown_path: Path, html_path: Path) -> None:
    """
    Write ``report.html`` from ``report.md``: one self-contained file (the figures embedded as
    base64 PNGs, no external style or script), rendered with markdown-it-py.

    :param markdown_path: the Markdown report (its images are files in the same folder)
    :param html_path: destination
    :raises ValueError: if the report links an image that is not there
    """
    from markdown_it import MarkdownIt

    text = Path(markdown_path).read_text()
    body = MarkdownIt("commonmark", {"html": False}).enable("table").render(text)
    folder = Path(markdown_path).parent

    def embed(match: re.Match[str]) -> str:
        name = html.unescape(match.group(1))
        image = folder / name
        if not image.is_file() or image.parent != folder:
            raise ValueError(f"{markdown_path} links the image {name!r}, which is not in {folder}")
        data = base64.b64encode(image.read_bytes()).decode("ascii")
        return f'src="data:image/png;base64,{data}"'

    body = re.sub(r'src="([^"]+\.png)"', embed, body)
    title = text.splitlines()[0].lstrip("# ").strip() if text else "report"
    page = (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>{html.escape(title)}</title>\n<style>{_HTML_STYLE}</style>\n</head>\n"
        f"<body>\n{body}</body>\n</html>\n"
    )
    atomic_write_text(html_path, page)
