"""The report's Markdown sections, one function per stage, from the stages' results."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import pandas as pd

from sb3_hiddenparam.analysis.estimation import summary_table
from sb3_hiddenparam.analysis.parameter_value import WEAK_GAIN
from sb3_hiddenparam.analysis.probes import PROBES
from sb3_hiddenparam.models.features import FEATURE_SETS
from sb3_hiddenparam.pipeline.config import PipelineConfig
from sb3_hiddenparam.pipeline.stages import STATE_EFFECT_LABELS, ExplainResult, StructureResult


def estimation_lines(
    summary: pd.DataFrame,
    tasks: Mapping[str, Mapping[str, Any]],
    config: Mapping[str, Any],
    figure_name: str,
    floor: Mapping[str, float],
) -> list[str]:
    """
    The estimation part of the report: what was measured, the figure, the tables.

    :param summary: ``results.csv``
    :param tasks: ``{parameter: task}``
    :param config: the run's settings (``PipelineConfig.to_dict()``)
    :param figure_name: the estimation figure's file name
    :param floor: the probe's floor per parameter
    :return: Markdown lines
    """
    if not tasks and config.get("data"):
        return [
            "The recorded data carry no hidden-parameter labels: there is nothing to score "
            "against the truth. The features were learnt all the same (the models and the "
            "state effects below).",
            "",
        ]
    if not tasks:
        return [
            "No hidden parameter varies in this env (its `info['hidden_params']` is empty): "
            "there is nothing to estimate. The features were learnt all the same; the count "
            "below says how many varying parameters they show.",
            "",
        ]
    several = len(tasks) > 1
    used = PROBES[config.get("probe", "knn")]
    probe = used.description.format(n_neighbors=config["n_neighbors"]) + (
        f" on {config['n_labelled']} labelled / {config['n_test']} test trajectories, mean ± "
        f"sd over {config['n_eval_seeds']} evaluation seeds, each with fresh trajectories"
    )
    if several and used.name == "linear":
        probe += (
            " (the default with several parameters, where the paper's kNN cannot read each "
            "one from 30 labels: see 'The probes side by side')"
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


def probe_comparison_lines(table: pd.DataFrame, run_probe: str) -> list[str]:
    """
    The report's section on every probe (a run with several parameters): the last step's
    scores of the run's probe and of every other registered one, on the same features,
    labelled and test trajectories, with each probe's floor.

    :param table: from :func:`~sb3_hiddenparam.analysis.compare_probes`
    :param run_probe: the run's probe (the one of the figures and the tables above)
    :return: Markdown lines
    """
    probes = list(dict.fromkeys(table["probe"]))
    labels = [PROBES[probe].label for probe in probes]
    cells = table.assign(
        score=[
            f"{m:.3f} ± {0 if pd.isna(sd) else sd:.3f}"
            for m, sd in zip(table["mean"], table["std"], strict=True)
        ],
        probe=table["probe"].map(lambda name: PROBES[name].label),
    )
    wide = cells.pivot_table(
        index=["parameter", "features"],
        columns="probe",
        values="score",
        aggfunc="first",
        sort=False,
    )[labels]
    floors = (
        cells.drop_duplicates(["parameter", "probe"])
        .pivot_table(index="parameter", columns="probe", values="floor", sort=False)
        .round(3)[labels]
    )
    step = int(table["step"].max())
    return [
        "## The probes side by side",
        "",
        f"The same features, labelled and test trajectories scored by every probe at the last "
        f"step ({step}), mean ± sd over the evaluation seeds; this run's probe is the "
        f"{PROBES[run_probe].label}. With several parameters the kNN's neighbours must be close "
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


def _count_lines(count: pd.DataFrame, n_true: int) -> list[str]:
    table = count.set_index("features")
    ours = int(table.loc["Time-Invariant + Embedding", "count"])
    return [
        "## How many hidden parameters",
        "",
        f"Estimated from the features alone (no label): **{ours}** with Time-Invariant + "
        f"Embedding (the env reports {n_true}). {_views_sentence(count)} The count is the "
        "number of nonlinear coordinates that explain what the two views share (see the docs' "
        "How many hidden parameters); null_snr is the chance level of the signal-to-noise "
        "ratios (the views paired at random). TwoNN is scikit-dimension's intrinsic dimension "
        "of the features at the last step, the naive estimate, for comparison.",
        "",
        table.round(2).to_markdown(),
        "",
    ]


def _views_sentence(count: pd.DataFrame) -> str:
    n = int(count["n_trajectories"].iloc[0])
    if count["views"].iloc[0] == "episodes":
        return (
            f"Two episodes of each of {n} systems (the second from another start, with the "
            "first one's hidden parameters given to the reset) share what the hidden "
            "parameters set, and nothing else."
        )
    return (
        f"Two views of each of {n} fresh trajectories (the first part and a later part, the "
        "memory started afresh) share what the hidden parameters set, and what persists "
        "between them; the observation entries constant within a trajectory are set aside."
    )


def _disentanglement_lines(scores: pd.DataFrame, parameters: Sequence[str]) -> list[str]:
    if scores.empty:
        return []
    several = len(parameters) > 1
    return [
        "## Disentanglement",
        "",
        "The three feature sets at the last step of fresh labelled trajectories against the "
        f"true {', '.join(parameters)} (1 is best): DCI disentanglement, completeness and "
        "informativeness (held-out R²; gradient-boosted trees), MIG, and how well the axes "
        "of an unsupervised ICA (or PCA) with one axis per parameter each track one "
        "parameter (|Spearman| of the matched pairs, and the largest of the others)."
        + ("" if several else " With one parameter, DCI disentanglement is not defined."),
        "",
        scores.set_index("features").round(3).to_markdown(),
        "",
    ]


def _state_effect_lines(
    summary: pd.DataFrame,
    conv: dict[str, float],
    config: PipelineConfig,
    n_seeds: int,
    stateful_label: str,
) -> list[str]:
    parameter = summary.attrs.get("parameter", "the parameter")
    groups = list(dict.fromkeys(summary["group"]))
    wide = summary.pivot(index="variable", columns="group", values="ratio")
    wide = wide.loc[list(dict.fromkeys(summary["variable"])), groups]
    overall = summary[summary["group"] == "all"].set_index("variable")
    cells = pd.DataFrame(index=wide.index)
    for group in groups:
        part = summary[summary["group"] == group].set_index("variable")
        several = len(summary.attrs.get("parameters", [parameter])) > 1  # labels named
        cells[group if group == "all" or several else f"{parameter} {group}"] = [
            "constant"
            if pd.isna(part.loc[v, "ratio"])
            else (
                f"{part.loc[v, 'ratio']:.2f} [{part.loc[v, 'ratio_low']:.2f}, "
                f"{part.loc[v, 'ratio_high']:.2f}]"
                if group == "all" and n_seeds > 1
                else f"{part.loc[v, 'ratio']:.2f}"
            )
            for v in wide.index
        ]
    ranked = overall["ratio"].dropna().sort_values(ascending=False)
    top = ", ".join(f"{v} {r:.2f}" for v, r in ranked.head(3).items())
    conv_text = ", ".join(f"{k} {v:.1%}" for k, v in conv.items())
    return [
        "## State effects",
        "",
        f"Which state variables **{parameter}** acts on: per variable, the mean one-step "
        "prediction error of a stateless world model (an MLP with the same decoder and training "
        f"budget, which cannot know the parameter) divided by the {stateful_label} world "
        f"model's, on {config.n_effect_trajectories} held-out trajectories (> 1: knowing the "
        f"parameter helps predict it). {_STATEFUL_WHY[config.state_effect_model]} Geometric "
        f"mean over {n_seeds} stateless seeds [95 % t-interval]; "
        "split by value in the other columns. A variable that never changes has nothing to "
        "predict (*constant*).",
        "",
        f"Largest: {top}.",
        "",
        "![state effects](state_effects.png)",
        "",
        cells.to_markdown(),
        "",
        f"Validation loss drop over the last 20 % of the epochs (flat is 0): {conv_text}.",
        "",
    ]


#: Why the report's stateful model of the state effects is the one it is.
_STATEFUL_WHY = {
    "time_invariant": "The time-invariant model's memory is trained to serve every step of its "
    "trajectory, so it keeps what stays constant along it and gains little from the last "
    "transitions where no parameter acts (`state_effect_model`).",
    "baseline": "The baseline GRU's memory also keeps the last transitions, which can help it "
    "where no parameter acts (`state_effect_model=time_invariant` rules that out).",
}


def _imagination_lines(summary: pd.DataFrame) -> list[str]:
    row = summary.iloc[0]
    return [
        "## Imagined trajectories",
        "",
        "The time-invariant world model rolled forward on its own predictions from one "
        "observation and one action sequence, with the memory of each hidden-parameter value "
        f"held fixed (the mean memory of labelled trajectories with that value), against the "
        "real env run from the same state with the same actions and the true value (dashed). "
        f"Over {int(row['n_draws'])} draws of (start, {int(row['horizon'])} actions) from "
        "held-out trajectories:",
        "",
        f"- the imagined trajectory with the matching value's memory is closer to the real one "
        f"than with the farthest value's memory on **{row['fraction_closer']:.1%}** of (draw, "
        f"value) pairs (normalised error {row['mean_matching_error']:.3f} against "
        f"{row['mean_farthest_error']:.3f}; the real runs of the two values are "
        f"{row['mean_real_separation']:.3f} apart on average, and a pair closer than the "
        "model's error cannot be told apart);",
        f"- the imagined final **{row['variable']}** (the state-effect table's first variable) "
        f"is ordered across the values as the real one: Spearman mean "
        f"**{row['spearman_mean']:.2f}**, median {row['spearman_median']:.2f} "
        f"({int(row['spearman_defined'])} draws with an ordering).",
        "",
        "![imagined trajectories](imagined.png)",
        "",
    ]


def _no_imagination_lines(parameters: Sequence[str], skipped: str = "") -> list[str]:
    if skipped:
        text = f"Not drawn: {skipped}; the check compares imagined and real trajectories "
        text += "from the same state."
    else:
        why = (
            "the env has no varying hidden parameter"
            if not parameters
            else f"the env has {len(parameters)} hidden parameters ({', '.join(parameters)}): "
            "the real env needs every value, and a memory per value of one parameter averages "
            "over the others"
        )
        text = f"Not drawn: {why}. The check is defined for one hidden parameter at a time."
    return ["## Imagined trajectories", "", text, ""]


def _map_lines(
    scores: pd.DataFrame, config: PipelineConfig, figure: str, parameter: str | None
) -> list[str]:
    main = scores[(scores["space"] == "map")]
    pivot = main.pivot_table(index="features", columns=["score_name", "step"], values="score")
    pivot = pivot.reindex([f for f in FEATURE_SETS if f in pivot.index])
    pivot.columns = [f"{name} step {step}" for name, step in pivot.columns]
    return [
        f"## Maps: {parameter}" if parameter else "## Maps",
        "",
        f"{'t-SNE' if config.map_method == 'tsne' else 'UMAP'} maps of the three feature sets "
        "at steps 5, 10 and 15 of fresh trajectories"
        + (f", coloured by {parameter}" if parameter else "")
        + "; each panel's score is measured on the map (see the docs' Maps section).",
        "",
        f"![maps]({figure})",
        "",
        pivot.round(3).to_markdown(),
        "",
    ]


def resumed_lines(stages: dict[str, str]) -> list[str]:
    """A note on the stages a resumed run took over (none for an uninterrupted run)."""
    taken = [f"{stage} {how}" for stage, how in stages.items() if how in ("resumed", "reused")]
    if not taken:
        return []
    return [
        f"Resumed run ({', '.join(taken)}); the timings count only this run's part.",
        "",
    ]


def structure_lines(result: StructureResult) -> list[str]:
    """
    The structure stage's sections: how many hidden parameters, how disentangled.

    :param result: :func:`~sb3_hiddenparam.pipeline.stages.structure_stage`'s
    :return: Markdown lines
    """
    if result.count_skipped:
        count = ["## How many hidden parameters", "", f"Not counted: {result.count_skipped}.", ""]
    else:
        count = _count_lines(result.count, len(result.parameters))
    return count + _disentanglement_lines(result.disentanglement, result.parameters)


def parameter_value_lines(
    table: pd.DataFrame, n_trajectories: int, gains: pd.DataFrame | None = None
) -> list[str]:
    """
    The "can this be learned here" section: the oracle gain of the hidden parameters.

    :param table: :func:`~sb3_hiddenparam.analysis.parameter_value.parameter_value`'s
    :param n_trajectories: the held-out trajectories it was measured on
    :param gains: with several parameters, each one's gain told alone
        (:func:`~sb3_hiddenparam.analysis.parameter_value.parameter_gains`)
    :return: Markdown lines (none for an empty table)
    """
    if table.empty:
        return []
    alone = ""
    if gains is not None and not gains.empty:
        weak = [str(row.parameter) for row in gains.itertuples() if row.oracle_gain < WEAK_GAIN]
        alone = " Told one at a time: " + ", ".join(
            f"{row.parameter} {row.oracle_gain:.2f} (most on {row.variable}, "
            f"{row.variable_gain:.2f})"
            for row in gains.itertuples()
        )
        alone += (
            f"; {', '.join(weak)} barely act{'s' if len(weak) == 1 else ''} alone (below "
            f"{WEAK_GAIN}), so expect a weak estimate (`parameter_gains.csv`)."
            if weak
            else " (`parameter_gains.csv`)."
        )
    rows = table.set_index("variable")
    gain, recovered = float(rows.loc["all", "oracle_gain"]), rows.loc["all", "recovered"]
    per_variable = rows.drop(index="all")["oracle_gain"].dropna().sort_values(ascending=False)
    largest = ", ".join(f"{name} {value:.2f}" for name, value in per_variable.head(3).items())
    if gain < WEAK_GAIN and (per_variable < WEAK_GAIN).all():
        verdict = (
            f"Below {WEAK_GAIN}: the hidden parameters barely act on the transitions this "
            "collection policy visits, so no memory can read them well from these data; "
            "collect with a policy that makes them act (`--policy`), on a longer horizon, or "
            "choose another parameter."
        )
    elif recovered > 1.2:
        verdict = (
            "The time-invariant world model predicts better than the model told them "
            f"(`recovered` {recovered:.2f} > 1): its memory keeps more than the hidden "
            "parameters (what the last transitions show, say), so this gain is not all "
            "theirs; the estimation table says how much of them it reads."
        )
    elif recovered < 0.5:
        verdict = (
            f"Knowing them pays, but the time-invariant memory recovers only {recovered:.2f} "
            "of it (`recovered`): here the world models are the limit, not the data; a "
            "larger memory or decoder or longer training (`--auto`, `--set`) comes first."
        )
    else:
        verdict = (
            "Knowing them pays: what the memory recovers of it is the share below "
            f"(`recovered` {recovered:.2f} in all)."
        )
    return [
        "## Can this be learned here",
        "",
        "What knowing the hidden parameters is worth to the one-step loss the world models "
        "train on, under this collection policy: a stateless world model told them (their "
        "true values appended to every observation) against the same model not told them, "
        f"on {n_trajectories} held-out trajectories, in units of each variable's change sd. "
        f"The oracle gain (not told / told) is **{gain:.2f}** in all (largest: {largest}). "
        + verdict
        + alone
        + " `time_invariant` is the time-invariant world model, which must infer them "
        "(`parameter_value.csv`).",
        "",
        table.set_index("variable").round(3).to_markdown(),
        "",
    ]


def understanding_lines(result: ExplainResult, config: PipelineConfig) -> list[str]:
    """
    The understanding stage's sections: state effects, imagined trajectories, maps.

    :param result: :func:`~sb3_hiddenparam.pipeline.stages.understanding_stage`'s
    :param config: the run's settings
    :return: Markdown lines
    """
    n_seeds = int(result.state_effects_per_seed["seed"].nunique())
    value = result.parameter_value
    lines = parameter_value_lines(
        value, value.attrs.get("n_trajectories", 0), result.parameter_gains
    )
    lines += _state_effect_lines(
        result.state_effects, result.convergence, config, n_seeds, result.stateful_label
    )
    if len(result.imagination):
        lines += _imagination_lines(result.imagination)
    else:
        lines += _no_imagination_lines(result.parameters, result.imagination_skipped)
    several = len(result.parameters) > 1
    for name, figure in result.maps:
        scores = result.map_scores[result.map_scores["parameter"] == name]
        lines += _map_lines(scores, config, figure, name if several else None)
    return lines


def report_sections(
    config: PipelineConfig,
    structure: StructureResult,
    understanding: ExplainResult | None,
    comparison: pd.DataFrame | None,
) -> list[str]:
    """
    The report's sections after the estimation results, in order: every probe side by side
    (several parameters), structure, understanding.

    :param config: the run's settings
    :param structure: the structure stage's result
    :param understanding: the understanding stage's (``None``: the run had no stateless model)
    :param comparison: ``probe_comparison.csv`` (``None``: one parameter)
    :return: Markdown lines
    """
    lines = [] if comparison is None else probe_comparison_lines(comparison, config.probe)
    lines += structure_lines(structure)
    if understanding is not None:
        lines += understanding_lines(understanding, config)
    return lines


def state_effect_check_lines(
    checks: Mapping[str, pd.DataFrame], config: PipelineConfig
) -> list[str]:
    """
    The sections of ``hp-analyze explain --null`` and ``--seeds``: the state effects with the
    parameter held (beside the run's), and pooled over the stateful model's seeds.

    :param checks: ``"null"`` -> :func:`~sb3_hiddenparam.pipeline.explain.state_effect_null`'s
        table, ``"seeds"`` -> :func:`~sb3_hiddenparam.pipeline.explain.state_effect_seeds`'s
    :param config: the run's settings
    :return: Markdown lines (none without checks)
    """
    lines: list[str] = []
    if "null" in checks:
        table = checks["null"]
        lines += [
            "## State effects with the parameter held",
            "",
            f"The training data collected again with **{table.attrs['parameter']}** held at "
            f"{table.attrs['held']:g} ({table.attrs['n_trajectories']} trajectories), the "
            f"{STATE_EFFECT_LABELS[config.state_effect_model]} world model and a stateless one "
            "fitted on it with the run's settings: the ratio there (`null_ratio`) is what the "
            "memory gains with nothing to infer; a run ratio near its null ratio owes it to the "
            "memory, not to the parameter (`state_effect_null_compare.csv`).",
            "",
            table.round(2).to_markdown(),
            "",
        ]
    if "seeds" in checks:
        table = checks["seeds"]
        lines += [
            "## State effects over the stateful model's seeds",
            "",
            f"Stateful world models of seeds {table.attrs['seeds']} on the same training data, "
            "each paired with the stateless model of its seed and pooled (geometric mean, 95 % "
            "t-interval over the pairs: both models' seeds; `state_effect_seeds.csv`).",
            "",
            table.round(2).to_markdown(),
            "",
        ]
    return lines
