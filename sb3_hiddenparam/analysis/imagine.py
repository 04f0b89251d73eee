"""Imagined trajectories: world-model rollouts for a sweep of hidden-parameter values."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd
from gymnasium import spaces
from matplotlib.figure import Figure

from sb3_hiddenparam.analysis.tasks import data_tasks
from sb3_hiddenparam.common import check_bool, check_instance, check_int
from sb3_hiddenparam.data.dataset import TrajectoryDataset
from sb3_hiddenparam.data.periodic import periodic_difference, wrap_periodic
from sb3_hiddenparam.models.recurrent import RecurrentWorldModel

__all__ = [
    "DEFAULT_N_NEIGHBORS",
    "DEFAULT_N_VALUES",
    "check_imagination",
    "imagine_first_draw",
    "imagine_for_values",
    "memories_by_value",
    "plot_imagined_trajectories",
    "real_rollout",
]

#: Labelled trajectories averaged per value for a continuous parameter (the nearest ones).
DEFAULT_N_NEIGHBORS = 5
#: Values swept for a continuous parameter when none are given (evenly over the labelled range).
DEFAULT_N_VALUES = 5
#: Relative slack (of the labelled range) before a value counts as outside it.
_RANGE_TOLERANCE = 1e-9


def _parameter_name(data: TrajectoryDataset, name: str | None) -> str:
    """The hidden parameter to sweep: ``name``, or the dataset's only one."""
    columns = [str(c) for c in data.hidden_params.columns]
    if not columns:
        raise ValueError(
            "data carry no hidden-parameter labels (data.hidden_params has no columns); the "
            "memories for a value come from labelled trajectories"
        )
    if name is None:
        if len(columns) > 1:
            raise ValueError(f"data have several hidden parameters {columns}; pass name=")
        return columns[0]
    if name not in columns:
        raise ValueError(f"name must be one of the labelled parameters {columns}, got {name!r}")
    return name


def memories_by_value(
    model: RecurrentWorldModel,
    data: TrajectoryDataset,
    values: Sequence[float] | np.ndarray | None = None,
    *,
    name: str | None = None,
    step: int | None = None,
    n_neighbors: int = DEFAULT_N_NEIGHBORS,
    allow_extrapolation: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """
    One world-model memory per hidden-parameter value, made from labelled trajectories.

    The world model has no parameter knob: its memory after observing a trajectory is what
    carries the parameter. The memory for a value is therefore the mean memory, after ``step``
    transitions, of the labelled trajectories with that value: for a discrete prior, all the
    labelled trajectories with exactly that value; for a continuous prior (or a value that no
    trajectory has), the ``n_neighbors`` labelled trajectories whose values are nearest. The
    mean over several trajectories averages out what each memory holds about its own
    trajectory (its states, its noise) and keeps what they share, the value; a single
    trajectory's memory, the other choice, is one noisy draw of it.

    :param model: a fitted world model
    :param data: labelled trajectories (``data.hidden_params[name]``), from the policy the model
        was trained on
    :param values: the values (default: the discrete prior's set, or ``DEFAULT_N_VALUES``
        values evenly over the labelled range of a continuous one)
    :param name: the hidden parameter (default: the data's only one)
    :param step: the memory index, transitions observed (default: the model's
        ``train_horizon_``, or the data's horizon if shorter); past a trajectory's length its
        last memory is held
    :param n_neighbors: labelled trajectories averaged per value of a continuous parameter
    :param allow_extrapolation: allow values outside the labelled range; their memory is then
        that of the nearest labelled trajectories (the edge of the range: the model is not asked
        to extrapolate, so the imagined system is the edge's, not the value's)
    :return: ``(values, memories)``: float64 ``(V,)`` and float32 ``(V, hidden_size)``
    :raises ValueError: on unlabelled data, an unknown name, a bad ``step``, or a value outside
        the labelled range (an extrapolation) unless ``allow_extrapolation``
    """
    name = _parameter_name(data, name)
    n_neighbors = check_int(n_neighbors, "n_neighbors", low=1)
    allow_extrapolation = check_bool(allow_extrapolation, "allow_extrapolation")
    labels = data.hidden_params[name].to_numpy(dtype=np.float64)
    task = data_tasks(data, [name])[name]
    discrete = task["kind"] == "classification"
    low, high = float(labels.min()), float(labels.max())
    if values is None:
        values = task["classes"] if discrete else np.linspace(low, high, DEFAULT_N_VALUES)
    vals = np.asarray(values, dtype=np.float64)
    if vals.ndim != 1 or vals.size == 0 or not np.all(np.isfinite(vals)):
        raise ValueError(
            f"values must be a non-empty 1-D sequence of finite numbers, got {values!r}"
        )
    slack = _RANGE_TOLERANCE * max(high - low, 1.0)
    outside = (vals < low - slack) | (vals > high + slack)
    if outside.any() and not allow_extrapolation:
        raise ValueError(
            f"values {vals[outside].tolist()} of {name!r} lie outside the labelled range "
            f"[{low:g}, {high:g}]: that would be an extrapolation (the memory comes from "
            "labelled trajectories); pass allow_extrapolation=True to use the nearest labelled "
            "trajectories' memory, or label trajectories with those values"
        )
    horizon = int(model.train_horizon_ or data.horizon)
    step = min(horizon, data.horizon) if step is None else step
    step = check_int(step, "step", low=0, high=data.horizon)
    memory = model.memory(data)[:, step]
    out = np.empty((vals.size, model.hidden_size), dtype=np.float32)
    for i, value in enumerate(vals):
        exact = np.isclose(labels, value, rtol=1e-9, atol=1e-12)
        if discrete and exact.any():
            rows = np.flatnonzero(exact)
        else:
            rows = np.argsort(np.abs(labels - value), kind="stable")[:n_neighbors]
        out[i] = memory[rows].mean(axis=0)
    return vals, out


def _observation_names(data: TrajectoryDataset | None, obs_dim: int) -> tuple[str, ...]:
    if data is not None and len(data.observation_names) == obs_dim:
        return tuple(data.observation_names)
    return tuple(f"x{i}" for i in range(obs_dim))


def _check_variables(variables: Sequence[str] | None, names: Sequence[str]) -> list[str]:
    """``variables`` (default: all of ``names``), or a ``ValueError`` listing the valid ones."""
    if variables is None:
        return list(names)
    if isinstance(variables, str):
        variables = [variables]
    unknown = [v for v in variables if v not in names]
    if unknown or not variables:
        raise ValueError(
            f"variables {list(unknown) or list(variables)} are not observation names; the valid "
            f"ones are {list(names)}"
        )
    return list(variables)


def _check_actions(actions: Any, space: spaces.Space, horizon: int | None = None) -> np.ndarray:
    """One action sequence: ``(T,)`` for a Discrete space, ``(T, act_dim)`` for a Box."""
    act = np.asarray(actions)
    if isinstance(space, spaces.Discrete):
        expected = "(T,) (one Discrete action per step)"
        ok = act.ndim == 1
    else:
        act_dim = space.shape[0] if space.shape else 1
        expected = f"(T, {act_dim}) (one action of {space} per step)"
        ok = act.ndim == 2 and act.shape[1] == act_dim
    if not ok or act.shape[0] == 0:
        raise ValueError(f"actions must have shape {expected}, got shape {act.shape}")
    if horizon is not None and act.shape[0] != horizon:
        raise ValueError(
            f"actions must hold horizon={horizon} steps, shape ({horizon}, ...), got shape "
            f"{act.shape}"
        )
    return act


def real_rollout(
    env: gym.Env,
    initial_observation: Any,
    actions: Any,
    hidden_params: Mapping[str, float],
) -> tuple[np.ndarray, int]:
    """
    Run the real env from an observation with given actions and hidden values.

    ``env`` is reset with ``options={"initial_state": initial_observation, "hidden_params":
    hidden_params}`` (the reset options of the hidden-parameter contract, which every
    ``gym_hp_envs`` env takes), then stepped with ``actions``. After a termination the last
    observation is held, as in a ``TrajectoryDataset``'s padding. The env is left open (the
    caller's to close) and may be reused: each call starts from its own reset.

    :param env: the env, e.g. ``gymnasium.make(env_id, **env_kwargs)``, of the dataset's env
    :param initial_observation: (obs_dim,)
    :param actions: (T,) Discrete actions or (T, act_dim)
    :param hidden_params: the values, by name
    :return: ``(observations, length)``: float32 (T+1, obs_dim) and the steps before the
        episode ended (T if it did not)
    :raises TypeError: if ``env`` is not a Gymnasium env
    """
    check_instance(env, gym.Env, "env", "a gymnasium.Env (e.g. gymnasium.make(env_id))")
    act = _check_actions(actions, env.action_space)
    obs, _ = env.reset(
        options={
            "initial_state": np.asarray(initial_observation),
            "hidden_params": dict(hidden_params),
        }
    )
    out = np.empty((len(act) + 1, obs.shape[0]), dtype=np.float32)
    out[0] = obs
    length = len(act)
    for t, action in enumerate(act):
        a = int(action) if isinstance(env.action_space, spaces.Discrete) else action
        obs, _, terminated, truncated, _ = env.step(a)
        out[t + 1] = obs
        if terminated or truncated:
            out[t + 2 :] = obs
            length = t + 1
            break
    return out, length


def _long_frame(
    values: np.ndarray, trajectories: np.ndarray, names: Sequence[str], column: str
) -> pd.DataFrame:
    """(V, T+1, obs_dim) -> long rows value, step, variable, ``column``."""
    v, steps, dim = trajectories.shape
    return pd.DataFrame(
        {
            "value": np.repeat(values, steps * dim),
            "step": np.tile(np.repeat(np.arange(steps), dim), v),
            "variable": np.tile(np.asarray(names, dtype=object), v * steps),
            column: trajectories.reshape(-1).astype(np.float64),
        }
    )


def imagine_for_values(
    model: RecurrentWorldModel,
    data: TrajectoryDataset,
    initial_observation: Any,
    actions: Any,
    values: Sequence[float] | np.ndarray | None = None,
    *,
    name: str | None = None,
    env: gym.Env | None = None,
    variables: Sequence[str] | None = None,
    **memory_options: Any,
) -> pd.DataFrame:
    """
    Imagined trajectories from one observation and one action sequence, for a sweep of
    hidden-parameter values: the paper's "imagined trajectories" figure as a table.

    Each value's memory comes from :func:`memories_by_value`; the model rolls forward on its
    own predictions with that memory held (:meth:`RecurrentWorldModel.imagine`), all values
    in one batch. Given ``env`` (the only part that needs a simulator), the real env is run
    from the same observation with the same actions and the value itself
    (:func:`real_rollout`).

    :param model: a fitted world model
    :param data: labelled trajectories (and the observation names, ``data.observation_names``)
    :param initial_observation: (obs_dim,)
    :param actions: (T,) for a Discrete action space, else (T, act_dim)
    :param values: the values (see :func:`memories_by_value`)
    :param name: the hidden parameter (default: the data's only one)
    :param env: the real env to run beside the imagined trajectories (default: none), e.g.
        ``gymnasium.make(data.metadata["env_id"], **data.metadata["env_kwargs"])``; left open
    :param variables: the observation names to keep (default: all)
    :param memory_options: ``step``, ``n_neighbors`` and ``allow_extrapolation`` of
        :func:`memories_by_value`
    :return: long DataFrame with columns ``value``, ``step`` (0 to T), ``variable``,
        ``imagined`` (periodic entries, ``data.observation_periods``, wrapped into the range
        the env keeps them in), and with ``env`` also ``real`` and ``real_length`` (the real
        episode's steps; past them ``real`` holds the last observation)
    :raises ValueError: on unknown variables, actions that do not fit the action space, or
        values outside the labelled range (see :func:`memories_by_value`)
    """
    names = _observation_names(data, model.obs_dim)
    keep = _check_variables(variables, names)
    obs = np.asarray(initial_observation, dtype=np.float32)
    if obs.shape != (model.obs_dim,):
        raise ValueError(
            f"initial_observation must have shape ({model.obs_dim},), got shape {obs.shape}"
        )
    act = _check_actions(actions, model.action_space)
    name = _parameter_name(data, name)
    vals, memories = memories_by_value(model, data, values, name=name, **memory_options)
    v = vals.size
    imagined = model.imagine(
        np.broadcast_to(obs, (v, model.obs_dim)),
        np.broadcast_to(act, (v, *act.shape)),
        memories,
    )
    imagined = wrap_periodic(imagined, data.observation_periods)
    frame = _long_frame(vals, imagined, names, "imagined")
    if env is not None:
        real = np.empty_like(imagined)
        lengths = np.empty(v, dtype=np.int64)
        for i, value in enumerate(vals):
            real[i], lengths[i] = real_rollout(env, obs, act, {name: float(value)})
        frame["real"] = _long_frame(vals, real, names, "real")["real"].to_numpy()
        frame["real_length"] = np.repeat(lengths, imagined.shape[1] * model.obs_dim)
    frame = frame[frame["variable"].isin(keep)].reset_index(drop=True)
    frame.attrs["parameter"] = name
    return frame


def imagine_first_draw(
    model: RecurrentWorldModel,
    labelled: TrajectoryDataset,
    held_out: TrajectoryDataset,
    draws: pd.DataFrame,
    horizon: int,
    *,
    name: str | None = None,
    env: gym.Env | None = None,
) -> pd.DataFrame:
    """
    :func:`imagine_for_values` from where the first draw of :func:`check_imagination` starts
    (its ``draws`` table): the example a report shows.

    :param model: the fitted world model the check ran
    :param labelled: the check's labelled trajectories
    :param held_out: the check's held-out trajectories
    :param draws: the check's ``draws`` table
    :param horizon: the check's horizon
    :param name: the hidden parameter (default: the data's only one)
    :param env: the real env (default: none)
    :return: :func:`imagine_for_values`' table
    """
    first = draws.iloc[0]
    i, t0 = int(first["trajectory"]), int(first["start_step"])
    return imagine_for_values(
        model,
        labelled,
        held_out.observations[i, t0],
        held_out.actions[i, t0 : t0 + horizon],
        name=name,
        env=env,
    )


def _spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman's rho, NaN where either side is constant (no ordering to compare)."""
    if np.ptp(x) == 0 or np.ptp(y) == 0:
        return float("nan")
    return float(pd.Series(x).corr(pd.Series(y), method="spearman"))


def check_imagination(
    model: RecurrentWorldModel,
    labelled: TrajectoryDataset,
    held_out: TrajectoryDataset,
    env: gym.Env,
    *,
    variable: str,
    n_draws: int = 50,
    horizon: int = 20,
    values: Sequence[float] | np.ndarray | None = None,
    name: str | None = None,
    seed: int = 0,
    **memory_options: Any,
) -> dict[str, pd.DataFrame]:
    """
    How well imagined trajectories match the real env, over many draws.

    A draw is one (initial observation, action sequence) pair: a random trajectory of
    ``held_out`` that lasts at least ``horizon`` transitions, a random time step ``t`` of it
    (``0 <= t <= length - horizon``), its observation at ``t`` and the ``horizon`` actions it
    took next (so the actions come from the data-collection policy, in states like those it
    visited). For each draw and each true value ``v`` (the sweep's values), the real env is run
    with ``v`` and the model imagines with every value's memory. Then:

    - the error of an imagined trajectory against a real one is the mean, over the steps
      1 to ``horizon`` and over the observation entries, of ``|imagined - real| / obs_std_``
      (the model's per-entry normalisation, so that entries in different units weigh alike;
      an L1 distance, as the model's training loss), where the difference of a periodic
      entry (``labelled.observation_periods``, e.g. a heading) is the shorter way round;
    - ``matching_error`` uses the memory of ``v`` itself, ``farthest_error`` the memory of the
      value farthest from ``v`` in the sweep (of two as far, the lower one; so for the middle
      of three values the lowest); ``matching_closer`` says whether the first is
      smaller;
    - per draw, ``spearman_imagined_real`` is Spearman's rho between the imagined final values
      of ``variable`` (each value's memory; actions and start as in the draw) and the real
      final values (each value in the env), across the values: 1 when the imagined
      trajectories end in the same order as the real ones. ``spearman_imagined`` and
      ``spearman_real`` are the rho of each against the values themselves. A side whose final
      values are all equal has no ordering and gives NaN (left out of the means).

    :param model: a fitted world model
    :param labelled: labelled trajectories, for the memories (:func:`memories_by_value`)
    :param held_out: trajectories the draws come from (not used for fitting), from the same
        env and policy
    :param env: the real env (of the data's env id and kwargs), the only part that needs a
        simulator; reset with the draws' states and values (:func:`real_rollout`), left open
    :param variable: the observation name of the Spearman comparison
    :param n_draws: number of draws
    :param horizon: steps per rollout
    :param values: the sweep (default: see :func:`memories_by_value`)
    :param name: the hidden parameter (default: the labelled data's only one)
    :param seed: seed of the draws
    :param memory_options: ``step`` and ``n_neighbors`` of :func:`memories_by_value`
    :return: ``{"pairs": ..., "draws": ..., "per_step": ..., "summary": ...}``: one row per
        (draw, true value) with ``matching_error``, ``farthest_error``, ``farthest_value``,
        ``matching_closer``, ``real_separation`` (the same error between the real
        trajectories with the value and with the farthest value: how far apart the two
        values' real flights are, the margin the model's error must stay under for the
        matching memory to win), ``real_length``; one row per draw with the three Spearman rhos,
        the trajectory and time step; the mean normalised error per step for the matching and
        the farthest memory; one summary row (``fraction_closer`` over the pairs,
        ``fraction_draws_all_closer``, the mean and median of ``spearman_imagined_real``, the
        number of draws where it is defined, the mean errors)
    """
    names = _observation_names(labelled, model.obs_dim)
    (var,) = _check_variables([variable], names)
    var_index = names.index(var)
    n_draws = check_int(n_draws, "n_draws", low=1)
    horizon = check_int(horizon, "horizon", low=1)
    name = _parameter_name(labelled, name)
    vals, memories = memories_by_value(model, labelled, values, name=name, **memory_options)
    if vals.size < 2:
        raise ValueError(f"the sweep needs at least two values, got {vals.tolist()}")
    long_enough = np.flatnonzero(held_out.lengths >= horizon)
    if long_enough.size == 0:
        raise ValueError(
            f"no held-out trajectory lasts horizon={horizon} transitions (the longest has "
            f"{int(held_out.lengths.max())}); collect longer ones or lower horizon"
        )
    farthest = np.argmax(np.abs(vals[None, :] - vals[:, None]), axis=1)
    std = np.asarray(model.obs_std_, dtype=np.float64)
    periods = labelled.observation_periods
    rng = np.random.default_rng(seed)
    v = vals.size
    pair_rows: list[dict[str, Any]] = []
    draw_rows: list[dict[str, Any]] = []
    step_errors = np.zeros((2, horizon))
    for d in range(n_draws):
        i = int(rng.choice(long_enough))
        t0 = int(rng.integers(0, int(held_out.lengths[i]) - horizon + 1))
        obs = held_out.observations[i, t0]
        act = held_out.actions[i, t0 : t0 + horizon]
        imagined = model.imagine(
            np.broadcast_to(obs, (v, model.obs_dim)),
            np.broadcast_to(act, (v, *act.shape)),
            memories,
        ).astype(np.float64)
        imagined = wrap_periodic(imagined, periods)
        real = np.empty_like(imagined)
        lengths = np.empty(v, dtype=np.int64)
        for j, value in enumerate(vals):
            r, lengths[j] = real_rollout(env, obs, act, {name: float(value)})
            real[j] = r
        # error[j, k, t]: real with value j against imagined with memory k, at step t
        gap = periodic_difference(imagined[None, :, 1:], real[:, None, 1:], periods)
        error = (np.abs(gap) / std).mean(axis=3)
        for j in range(v):
            k = int(farthest[j])
            m, f = float(error[j, j].mean()), float(error[j, k].mean())
            real_gap = periodic_difference(real[j, 1:], real[k, 1:], periods)
            separation = float((np.abs(real_gap) / std).mean())
            step_errors[0] += error[j, j]
            step_errors[1] += error[j, k]
            pair_rows.append(
                {
                    "draw": d,
                    "value": float(vals[j]),
                    "farthest_value": float(vals[k]),
                    "matching_error": m,
                    "farthest_error": f,
                    "matching_closer": m < f,
                    "real_separation": separation,
                    "real_length": int(lengths[j]),
                }
            )
        final_imagined = imagined[:, -1, var_index]
        final_real = real[:, -1, var_index]
        draw_rows.append(
            {
                "draw": d,
                "trajectory": i,
                "start_step": t0,
                "spearman_imagined_real": _spearman(final_imagined, final_real),
                "spearman_imagined": _spearman(vals, final_imagined),
                "spearman_real": _spearman(vals, final_real),
            }
        )
    pairs = pd.DataFrame(pair_rows)
    draws = pd.DataFrame(draw_rows)
    per_step = pd.DataFrame(
        {
            "step": np.arange(1, horizon + 1),
            "matching_error": step_errors[0] / len(pairs),
            "farthest_error": step_errors[1] / len(pairs),
        }
    )
    rho = draws["spearman_imagined_real"]
    summary = pd.DataFrame(
        [
            {
                "env_id": labelled.metadata.get("env_id", env.spec.id if env.spec else ""),
                "parameter": name,
                "variable": var,
                "n_draws": n_draws,
                "horizon": horizon,
                "n_values": v,
                "fraction_closer": float(pairs["matching_closer"].mean()),
                "fraction_draws_all_closer": float(
                    pairs.groupby("draw")["matching_closer"].all().mean()
                ),
                "mean_matching_error": float(pairs["matching_error"].mean()),
                "mean_farthest_error": float(pairs["farthest_error"].mean()),
                "mean_real_separation": float(pairs["real_separation"].mean()),
                "spearman_mean": float(rho.mean()),
                "spearman_median": float(rho.median()),
                "spearman_defined": int(rho.notna().sum()),
                "spearman_real_mean": float(draws["spearman_real"].mean()),
            }
        ]
    )
    return {"pairs": pairs, "draws": draws, "per_step": per_step, "summary": summary}


def plot_imagined_trajectories(
    frame: pd.DataFrame,
    *,
    variables: Sequence[str] | None = None,
    units: Mapping[str, str] | None = None,
    col_wrap: int = 4,
    palette: str = "viridis",
    panel_size: float = 2.6,
) -> Figure:
    """
    One panel per state variable, one colour per value (a sequential palette): imagined
    trajectories solid, real ones dashed (when ``frame`` has a ``real`` column).

    :param frame: from :func:`imagine_for_values`
    :param variables: the variables to draw, in order (default: all in ``frame``)
    :param units: unit by variable name, shown in the titles (e.g. from
        ``gym_hp_envs.observation_units(env)``; ``""`` or missing: none)
    :param col_wrap: panels per row
    :param palette: a seaborn sequential palette name
    :param panel_size: inches per panel
    :return: the figure (save it with ``fig.savefig(path)``)
    :raises ValueError: on unknown variables or a frame without the columns
    """
    import matplotlib.pyplot as plt
    import seaborn as sns

    needed = {"value", "step", "variable", "imagined"}
    if not isinstance(frame, pd.DataFrame) or not needed <= set(frame.columns):
        raise ValueError(
            f"frame must be a DataFrame from imagine_for_values with columns {sorted(needed)}"
        )
    present = list(dict.fromkeys(frame["variable"]))
    keep = _check_variables(variables, present)
    col_wrap = check_int(col_wrap, "col_wrap", low=1)
    values = np.sort(frame["value"].unique())
    colours = sns.color_palette(palette, len(values))
    ncols = min(col_wrap, len(keep))
    nrows = -(-len(keep) // ncols)
    fig, axes = plt.subplots(
        nrows, ncols, figsize=(panel_size * ncols, panel_size * 0.8 * nrows), squeeze=False
    )
    has_real = "real" in frame.columns
    for ax, var in zip(axes.flat, keep, strict=False):
        sub = frame[frame["variable"] == var]
        for colour, value in zip(colours, values, strict=True):
            rows = sub[sub["value"] == value].sort_values("step")
            ax.plot(rows["step"], rows["imagined"], color=colour, linewidth=1.4)
            if has_real:
                ax.plot(rows["step"], rows["real"], color=colour, linestyle="--", linewidth=1.0)
        unit = (units or {}).get(var, "")
        ax.set_title(f"{var} ({unit})" if unit else var, fontsize=9)
        ax.tick_params(labelsize=7)
        ax.set_xlabel("step", fontsize=8)
    for ax in list(axes.flat)[len(keep) :]:
        ax.set_visible(False)
    name = frame.attrs.get("parameter", "value")
    handles = [
        plt.Line2D([], [], color=c, label=f"{v:.3g}") for c, v in zip(colours, values, strict=True)
    ]
    handles.append(plt.Line2D([], [], color="k", label="imagined"))
    if has_real:
        handles.append(plt.Line2D([], [], color="k", linestyle="--", label="real"))
    fig.legend(handles=handles, title=name, loc="center right", fontsize=8, title_fontsize=8)
    fig.tight_layout(rect=(0, 0, 0.86, 1))
    plt.close(fig)  # returned, not shown
    return fig
