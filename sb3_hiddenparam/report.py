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


def plot_estimation(
    results: pd.DataFrame, task: Mapping[str, Any], out_dir: Path, *, title: str = ""
) -> Path:
    """
    Three curves (one per feature set) of the per-step kNN score, mean over seeds with a
    one-standard-deviation band; chance level marked for classification.

    :param results: per-seed results of ``evaluate_hidden_param_estimation``
    :param task: from ``parameter_task``
    :param out_dir: folder for ``accuracy.png`` (classification) or ``error.png`` (regression)
    :param title: figure title
    :return: the PNG path
    """
    classification = task["kind"] == "classification"
    sns.set_theme(style="whitegrid", context="notebook")
    fig, ax = plt.subplots(figsize=(7, 4.5))
    sns.lineplot(
        data=results,
        x="step",
        y="value",
        hue="features",
        hue_order=[f for f in FEATURE_SETS if f in set(results["features"])],
        errorbar="sd",
        ax=ax,
    )
    if classification:
        chance = 1.0 / len(task["classes"])
        ax.axhline(
            chance, color="grey", linestyle="--", linewidth=1, label=f"chance ({chance:.2f})"
        )
        ax.set_ylabel("kNN accuracy")
        ax.set_ylim(0, 1.02)
    else:
        ax.set_ylabel("kNN mean absolute error / prior range")
        ax.set_ylim(bottom=0)
    n_seeds = results["seed"].nunique()
    ax.set_xlabel("time step (transitions observed)")
    ax.set_title(f"{title} (mean ± sd over {n_seeds} seeds)")
    ax.legend(loc="best")
    fig.tight_layout()
    path = out_dir / ("accuracy.png" if classification else "error.png")
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    return path


def summary_table(summary: pd.DataFrame, steps: list[int] | None = None) -> pd.DataFrame:
    """
    A wide table ``mean ± std`` with one row per feature set and one column per chosen step.

    :param summary: from ``summarize_estimation``
    :param steps: steps to show (default: 0, 1, 5, 10, 20 and the last)
    """
    last = int(summary["step"].max())
    if steps is None:
        steps = sorted({s for s in (0, 1, 5, 10, 20, last) if s <= last})
    chosen = summary[summary["step"].isin(steps)].copy()
    chosen["cell"] = chosen.apply(
        lambda r: f"{r['mean']:.3f} ± {0 if pd.isna(r['std']) else r['std']:.3f}", axis=1
    )
    table = chosen.pivot(index="features", columns="step", values="cell")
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
    :param meta: ``config``, ``timings_s``, ``parameter``, ``task``, ``versions``, ``data``
        and optionally ``stages`` (what each stage did, from ``PipelineResult.stages``)
    :param history: world-model training history (with a ``model`` column)
    :param figure_name: the figure's file name in the same folder
    :param extra: Markdown lines after the results (the understanding stage's sections)
    """
    config = meta["config"]
    task = meta["task"]
    metric = "kNN accuracy" if task["kind"] == "classification" else "kNN normalised MAE"
    last = int(summary["step"].max())
    lines = [
        f"# Hidden-parameter analysis: {config['env_id']}",
        "",
        f"Hidden parameter **{meta['parameter']}** ({task['kind']}); {metric} of a "
        f"k={config['n_neighbors']} nearest-neighbour probe on {config['n_labelled']} labelled / "
        f"{config['n_test']} test "
        f"trajectories, mean ± sd over {config['n_eval_seeds']} evaluation seeds, each with fresh "
        "trajectories.",
        "",
        f"![{metric}]({figure_name})",
        "",
        "## Results",
        "",
        summary_table(summary).to_markdown(),
        "",
        f"Last step ({last}):",
        "",
    ]
    final = summary[summary["step"] == last].set_index("features")
    for name in FEATURE_SETS:
        if name in final.index:
            row = final.loc[name]
            lines.append(
                f"- {name}: {row['mean']:.3f} ± {0 if pd.isna(row['std']) else row['std']:.3f} "
                f"(min {row['min']:.3f}, max {row['max']:.3f})"
            )
    if task["kind"] == "classification":
        lines.append(f"- chance: {1 / len(task['classes']):.3f}")
    last_epochs = history.groupby("model").tail(1).set_index("model")
    lines += ["", *extra]
    timings = dict(meta["timings_s"])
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
