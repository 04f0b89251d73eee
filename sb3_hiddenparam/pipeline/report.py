"""report.md and report.html: the stages' sections, the training, timings, settings and
package versions."""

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

import pandas as pd

from sb3_hiddenparam.analysis.estimation import estimation_figure_name
from sb3_hiddenparam.io import atomic_write_text
from sb3_hiddenparam.pipeline.sections import estimation_lines, resumed_lines
from sb3_hiddenparam.type_aliases import PathLike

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


def env_label(config: Mapping[str, Any]) -> str:
    """The run's env as a reader knows it: its id, or the wrapped env's with the parameters
    given it (``hp-analyze run --env ID --hidden ...``, the id ``HP-Wrapped-v0``)."""
    kwargs = config.get("env_kwargs") or {}
    if config["env_id"] == "HP-Wrapped-v0" and "env" in kwargs:
        label = f"{kwargs['env']} with {', '.join(kwargs.get('hidden', {}))} hidden"
    else:
        label = str(config["env_id"])
    if config.get("data") and label != Path(config["data"]).name:
        return f"{config['data']} (recorded on {label})"
    if config.get("data"):
        return str(config["data"])
    return label


def split_lines(data: Mapping[str, Any]) -> list[str]:
    """How a run on recorded data split its file (``config.json``'s ``data``); none for a
    run that collected its data."""
    if "file" not in data:
        return []
    (start, end), (n_sets, size) = data["held_out"], data["evaluation_sets"]
    where = "where the file says (hp-analyze collect)" if data["recorded_split"] else "by default"
    scored = (
        f"the evaluation's {n_sets} sets of {size} are its first {n_sets * size}, in order"
        if n_sets
        else "the data carry no labels, so nothing is scored against the truth"
    )
    n_train = data["train"][1]
    unused = f" (of the {start} before the held-out ones)" if n_train < start else ""
    return [
        f"Recorded data: {data['file']} holds {data['n_in_file']} trajectories, split {where}: "
        f"the first {n_train}{unused} train the models; trajectories {start} to {end - 1} "
        f"are held out ({scored}; the state effects, maps and disentanglement read them too).",
        "",
    ]


def package_versions() -> dict[str, str]:
    """Versions of Python and of the packages that shape the results."""
    versions = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            versions[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


#: The mark of a report made with ``--quick`` (the first lines of report.md and report.html).
QUICK_BANNER = (
    "> **Smoke test (`--quick`)**: this run used a tiny budget (a few trajectories and epochs) "
    "to check that everything runs; its numbers say nothing about the method. Run without "
    "`--quick` for the paper's scale."
)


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
    :param extra: Markdown lines after the results (the other stages' sections,
        :func:`~sb3_hiddenparam.pipeline.sections.report_sections`)
    """
    config = meta["config"]
    tasks = report_tasks(meta)
    lines = [f"# Hidden-parameter analysis: {env_label(config)}", ""]
    if config.get("quick"):
        lines += [QUICK_BANNER, ""]
    lines += estimation_lines(summary, tasks, config, figure_name, meta.get("probe_floor", {}))
    last_epochs = history.groupby("model").tail(1).set_index("model")
    lines += [*extra]
    timings = timings_table(meta).set_index("part")
    lines += [
        "## Training",
        "",
        last_epochs.drop(columns=["epoch"]).to_markdown(floatfmt=".4f", missingval="—"),
        "",
        *_stopping_lines(meta.get("epochs") or {}, config.get("patience"), config.get("n_epochs")),
        *_time_invariance_lines(meta.get("time_invariance")),
        "## Timings (seconds)",
        "",
        timings.round(2).to_markdown(),
        "",
        "The models are fitted side by side, so their fit times overlap.",
        "",
        *resumed_lines(meta.get("stages", {})),
        "## Settings",
        "",
        f"Seed: {config['seed']}. Data: {meta['data']['n_trajectories']} trajectories, mean "
        f"length {meta['data']['mean_length']:.1f} transitions.",
        "",
        *split_lines(meta["data"]),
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


def _time_invariance_lines(check: Mapping[str, Any] | None) -> list[str]:
    """What the time-invariance check found (none without ``time_invariance_limit``)."""
    if not check:
        return []
    line = (
        f"Time-invariance check: the time-invariant model's validation loss with permuted "
        f"memories is {check['ratio']:.2f} times the one with the true memories (limit "
        f"{check['limit']:g})"
    )
    if "kept" not in check:
        return [f"{line}: kept.", ""]
    kept = "the refit" if check["kept"] == "refit" else "the first fit"
    return [
        f"{line}: its memory held transient state, so it was fitted again without the "
        f"ordinary loss (ratio {check['refit_ratio']:.2f}; permuted validation loss "
        f"{check['val_loss_permuted']:.4f} before, {check['refit_val_loss_permuted']:.4f} "
        f"after): {kept} is kept.",
        "",
    ]


def _stopping_lines(
    epochs: Mapping[str, Mapping[str, Any]], patience: int | None, cap: int | None
) -> list[str]:
    """Where early stopping ended each world model's training (none without ``patience``),
    and which models the epoch cap ended while their validation loss still fell."""
    if not patience or not epochs:
        return []
    told = ", ".join(
        f"{name} trained {e['trained']} epochs and kept epoch {e['kept']}"
        for name, e in epochs.items()
    )
    lines = [
        f"Early stopping (patience {patience}, the lowest validation loss's weights kept; the "
        f"table shows the last epoch trained): {told}.",
        "",
    ]
    capped = [name for name, e in epochs.items() if e["trained"] == e["kept"] == cap]
    if cap is not None and capped:
        lines += [
            f"The epoch cap ({cap}), not early stopping, ended {' and '.join(capped)}: the "
            f"lowest validation loss was the last epoch's, so the models were still learning. "
            f"A longer budget (`--set n_epochs={2 * cap}`) may read the parameters better.",
            "",
        ]
    return lines


def write_reports(
    out_dir: PathLike,
    summary: pd.DataFrame,
    meta: Mapping[str, Any],
    history: pd.DataFrame,
    sections: Sequence[str],
) -> None:
    """
    Write ``report.md`` (:func:`write_report`) and ``report.html`` (:func:`write_html_report`)
    into a run folder: what ``hp-analyze run`` and ``explain`` both end with.

    :param out_dir: the run folder
    :param summary: ``results.csv``
    :param meta: ``config.json``
    :param history: ``training_history.csv``
    :param sections: the stages' sections after the estimation results
    """
    out = Path(out_dir)
    tasks = report_tasks(meta)
    figure = meta.get("figure", estimation_figure_name(tasks) if tasks else "")
    write_report(out / "report.md", summary, meta, history, figure, extra=sections)
    write_html_report(out / "report.md", out / "report.html")
    atomic_write_text(out / "timings.csv", timings_table(meta).to_csv(index=False))


def timings_table(meta: Mapping[str, Any]) -> pd.DataFrame:
    """
    A run's timings (``timings.csv``): one row per part, in the order the parts ran: the
    stages (``collect``, ``fit_world_models``, ``fit_embedder``, the evaluation, ``structure``,
    ``explain``, ``total``), then each model's fit (``fit: <archive name>``; fitted side by
    side, so they overlap: the embedder is fitted right after the time-invariant model, beside
    the models still fitting, so ``fit_embedder`` holds only what is left of it after
    ``fit_world_models``), then the parts of the structure and understanding stages.

    :param meta: ``config.json``
    :return: columns ``part`` and ``seconds``
    """
    parts = dict(meta["timings_s"])
    for prefix, key in (
        ("fit", "fit_timings_s"),
        ("structure", "structure_timings_s"),
        ("explain", "explain_timings_s"),
    ):
        parts.update({f"{prefix}: {k}": v for k, v in meta.get(key, {}).items()})
    return pd.DataFrame({"part": list(parts), "seconds": [float(v) for v in parts.values()]})


def report_tasks(meta: Mapping[str, Any]) -> dict[str, Any]:
    """
    ``{parameter: task}`` of a run's ``config.json``: its ``tasks``, or, for a run of 0.1
    (one parameter), its ``parameter`` and ``task``.
    """
    if "tasks" in meta:
        return dict(meta["tasks"])
    return {meta["parameter"]: meta["task"]}


_HTML_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 70rem; margin: 2rem auto; padding: 0 1rem;
       line-height: 1.45; color: #222; }
table { border-collapse: collapse; margin: 1rem 0; font-size: 0.9rem; }
th, td { border: 1px solid #ccc; padding: 0.25rem 0.5rem; text-align: right; }
th:first-child, td:first-child { text-align: left; }
img { max-width: 100%; }
pre { background: #f5f5f5; padding: 0.75rem; overflow-x: auto; }
blockquote { background: #fff4d6; border-left: 0.3rem solid #e0a800; margin: 1rem 0;
             padding: 0.5rem 1rem; }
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
