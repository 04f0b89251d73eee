"""The tables a sweep pools over training seeds from its finished cells' run folders: the
estimation (mean, sd and a stratified-bootstrap interval), the state effects and the
imagined-vs-real check (the mean with the lowest seed), and the estimation's figure."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pandas as pd

from sb3_hiddenparam.analysis.intervals import stratified_bootstrap
from sb3_hiddenparam.io import save_figure
from sb3_hiddenparam.type_aliases import PathLike


class SweepCell(Protocol):
    """What pooling reads of a sweep's cell (:class:`~.sweep.SweepCell`)."""

    @property
    def configuration(self) -> str: ...

    @property
    def env(self) -> str: ...

    @property
    def seed(self) -> int: ...

    @property
    def folder(self) -> str: ...

    def finished(self) -> bool:
        """Whether its run folder holds a finished run of its settings."""


#: Bootstrap resamples of the pooled table's intervals.
BOOTSTRAP_REPS = 2000
#: The columns of the pooled state effects (:func:`pool_state_effects`).
STATE_EFFECT_COLUMNS = (
    "configuration",
    "env",
    "variable",
    "group",
    "ratio",
    "ratio_min",
    "ratio_max",
    "n_seeds",
)
#: The columns of the pooled table (:func:`pool_sweep`).
POOLED_COLUMNS = (
    "configuration",
    "env",
    "parameter",
    "metric",
    "features",
    "step",
    "mean",
    "sd",
    "ci_low",
    "ci_high",
    "n_seeds",
    "seconds",
)
#: The columns of the pooled imagined-vs-real check (:func:`pool_imagined`).
IMAGINED_COLUMNS = (
    "configuration",
    "env",
    "parameter",
    "variable",
    "fraction_closer",
    "fraction_closer_min",
    "fraction_draws_all_closer",
    "spearman_mean",
    "spearman_mean_min",
    "mean_matching_error",
    "mean_farthest_error",
    "n_seeds",
)


def pool_sweep(
    cells: Sequence[SweepCell], *, reps: int = BOOTSTRAP_REPS, seed: int = 0
) -> pd.DataFrame:
    """
    The last step's estimation of the finished cells, pooled over training seeds per
    configuration, parameter and feature set: the mean over seeds and evaluation sets, the
    sd of the seeds' means, the 95 % stratified-bootstrap interval (training seeds resampled
    within each evaluation set: the j-th set of every seed is one stratum;
    :func:`~sb3_hiddenparam.analysis.stratified_bootstrap`) and the mean run time.

    :param cells: the sweep's cells (unfinished ones are left out)
    :param reps: bootstrap resamples
    :param seed: seed of the resampling
    :return: :data:`POOLED_COLUMNS`
    """
    return _pool_sweep([cell for cell in cells if cell.finished()], reps=reps, seed=seed)


def _pool_sweep(
    cells: Sequence[SweepCell], *, reps: int = BOOTSTRAP_REPS, seed: int = 0
) -> pd.DataFrame:
    """:func:`pool_sweep` of cells known to be finished."""
    frames: list[pd.DataFrame] = []
    seconds: dict[str, list[float]] = {}
    for cell in cells:
        folder = Path(cell.folder)
        if not (folder / "results_per_seed.csv").is_file():
            continue
        per_set = pd.read_csv(folder / "results_per_seed.csv")
        if not len(per_set):
            continue
        last = per_set[per_set["step"] == per_set.groupby("parameter")["step"].transform("max")]
        # each training seed has its own evaluation sets: the j-th of each is a stratum
        order = {value: j for j, value in enumerate(sorted(set(last["seed"])))}
        frames.append(
            last.assign(
                eval_set=last["seed"].map(order),
                configuration=cell.configuration,
                env=cell.env,
                train_seed=cell.seed,
            )
        )
        meta = json.loads((folder / "config.json").read_text())
        seconds.setdefault(cell.configuration, []).append(meta["timings_s"]["total"])
    if not frames:
        return pd.DataFrame(columns=list(POOLED_COLUMNS))
    results = pd.concat(frames, ignore_index=True)
    rows = []
    keys = ["configuration", "env", "parameter", "metric", "features", "step"]
    for key, group in results.groupby(keys, sort=False):
        scores = group.pivot_table(index="train_seed", columns="eval_set", values="value")
        mean, low, high = stratified_bootstrap(scores.to_numpy(), reps=reps, seed=seed)
        seed_means = scores.mean(axis=1)
        rows.append(
            {
                **dict(zip(keys, key, strict=True)),
                "mean": mean,
                "sd": float(seed_means.std(ddof=1)) if len(seed_means) > 1 else 0.0,
                "ci_low": low,
                "ci_high": high,
                "n_seeds": len(seed_means),
                "seconds": float(np.mean(seconds[key[0]])),
            }
        )
    return pd.DataFrame(rows, columns=list(POOLED_COLUMNS))


def _read_cells(cells: Sequence[SweepCell], name: str, **read: Any) -> pd.DataFrame | None:
    """The file ``name`` of every cell that has it, one table with each row's
    ``configuration`` and ``env`` (``None`` when no cell has it)."""
    frames = [
        pd.read_csv(Path(cell.folder) / name, **read).assign(
            configuration=cell.configuration, env=cell.env
        )
        for cell in cells
        if (Path(cell.folder) / name).is_file()
    ]
    return pd.concat(frames, ignore_index=True) if frames else None


def pool_state_effects(cells: Sequence[SweepCell]) -> pd.DataFrame:
    """
    The state effects of the finished cells (each run's ``state_effects.csv``: the stateless
    model's error over the stateful one's, per variable and group), pooled over training seeds
    per configuration: the geometric mean of the seeds' ratios, as the report pools its
    stateless seeds, and their lowest and highest.

    :param cells: the sweep's cells (unfinished ones, runs without the understanding stage and
        variables without a ratio are left out)
    :return: :data:`STATE_EFFECT_COLUMNS`
    """
    return _pool_state_effects([cell for cell in cells if cell.finished()])


def _pool_state_effects(cells: Sequence[SweepCell]) -> pd.DataFrame:
    """:func:`pool_state_effects` of cells known to be finished."""
    effects = _read_cells(cells, "state_effects.csv", dtype={"group": str})
    if effects is None:
        return pd.DataFrame(columns=list(STATE_EFFECT_COLUMNS))
    effects = effects.dropna(subset=["ratio"])
    keys = ["configuration", "env", "variable", "group"]
    pooled = effects.groupby(keys, sort=False)["ratio"].agg(
        ratio=lambda r: float(np.exp(np.log(r).mean())),
        ratio_min="min",
        ratio_max="max",
        n_seeds="count",
    )
    return pooled.reset_index()[list(STATE_EFFECT_COLUMNS)]


def pool_imagined(cells: Sequence[SweepCell]) -> pd.DataFrame:
    """
    The imagined-vs-real check of the finished cells (each run's ``imagined_summary.csv``),
    pooled over training seeds per configuration and parameter: the mean over seeds of the
    fraction of draws closer to their own value's real rollout, of the fraction of draws
    closer for every value, of the Spearman correlation and of the errors, with the lowest
    seed's fraction and correlation.

    :param cells: the sweep's cells (unfinished ones and runs that drew no imagined
        trajectories are left out)
    :return: :data:`IMAGINED_COLUMNS`
    """
    return _pool_imagined([cell for cell in cells if cell.finished()])


def _pool_imagined(cells: Sequence[SweepCell]) -> pd.DataFrame:
    """:func:`pool_imagined` of cells known to be finished."""
    summaries = _read_cells(cells, "imagined_summary.csv")
    if summaries is None:
        return pd.DataFrame(columns=list(IMAGINED_COLUMNS))
    keys = ["configuration", "env", "parameter", "variable"]
    pooled = summaries.groupby(keys, sort=False).agg(
        fraction_closer=("fraction_closer", "mean"),
        fraction_closer_min=("fraction_closer", "min"),
        fraction_draws_all_closer=("fraction_draws_all_closer", "mean"),
        spearman_mean=("spearman_mean", "mean"),
        spearman_mean_min=("spearman_mean", "min"),
        mean_matching_error=("mean_matching_error", "mean"),
        mean_farthest_error=("mean_farthest_error", "mean"),
        n_seeds=("fraction_closer", "count"),
    )
    return pooled.reset_index()[list(IMAGINED_COLUMNS)]


def plot_pooled(pooled: pd.DataFrame, path: PathLike) -> Path:
    """
    The pooled table as a figure: a panel per parameter, the last step's mean of each feature
    set per configuration, with its interval.

    :param pooled: :func:`pool_sweep`
    :param path: the figure file
    :return: the path
    """
    import matplotlib.pyplot as plt
    import seaborn as sns

    parameters = list(dict.fromkeys(pooled["parameter"]))
    features = list(dict.fromkeys(pooled["features"]))
    colours = sns.color_palette("colorblind", len(features))
    sizes = [pooled.loc[pooled["parameter"] == p, "configuration"].nunique() for p in parameters]
    fig, axes = plt.subplots(
        1,
        len(parameters),
        figsize=(max(7.0, 2.0 + 1.1 * sum(sizes) + 0.6 * len(parameters)), 4.2),
        squeeze=False,
        width_ratios=sizes,
    )
    width = 0.8 / len(features)
    for ax, parameter in zip(axes[0], parameters, strict=True):
        rows = pooled[pooled["parameter"] == parameter]
        configurations = list(dict.fromkeys(rows["configuration"]))
        for i, name in enumerate(features):
            part = rows[rows["features"] == name].set_index("configuration").reindex(configurations)
            x = np.arange(len(configurations)) + (i - (len(features) - 1) / 2) * width
            ax.errorbar(
                x,
                part["mean"],
                yerr=[part["mean"] - part["ci_low"], part["ci_high"] - part["mean"]],
                fmt="o",
                color=colours[i],
                label=name,
                capsize=3,
            )
        ax.set_xticks(np.arange(len(configurations)), configurations, rotation=20, ha="right")
        ax.set_xlim(-0.6, len(configurations) - 0.4)
        ax.set_ylabel(f"{rows['metric'].iloc[0]} at the last step")
        ax.set_title(parameter)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(features), fontsize="small")
    fig.suptitle("Mean over training seeds, 95 % stratified-bootstrap interval", fontsize="medium")
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    return save_figure(fig, path)
