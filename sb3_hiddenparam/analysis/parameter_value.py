"""How much knowing the hidden parameters is worth to the world model's loss ("can this be
learned here"): a stateless world model told them against one that is not, and how much of
the difference the time-invariant memory recovers."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd
from gymnasium import spaces

from sb3_hiddenparam.analysis.state_effects import prediction_errors
from sb3_hiddenparam.common import change_divisor
from sb3_hiddenparam.data.dataset import TrajectoryDataset
from sb3_hiddenparam.models.recurrent import RecurrentWorldModel
from sb3_hiddenparam.models.stateless import MLPWorldModel

#: Below this oracle gain (in all variables), the parameters barely act on the transitions
#: that the collection policy visits: no memory can read them well from such data.
WEAK_GAIN = 1.1
#: The columns of :func:`parameter_value`'s table.
PARAMETER_VALUE_COLUMNS = (
    "variable",
    "stateless",
    "told",
    "time_invariant",
    "oracle_gain",
    "memory_gain",
    "recovered",
)


def told_data(data: TrajectoryDataset, names: Sequence[str] | None = None) -> TrajectoryDataset:
    """
    ``data`` with its hidden parameters (or those of ``names``) appended to every observation
    (constant along each trajectory): what a model that is told them sees.

    :param data: labelled trajectories
    :param names: the parameters to tell (default: all)
    :return: a new dataset, ``obs_dim + k`` entries per observation
    :raises ValueError: if the data carry no hidden parameters, or not one of ``names``
    """
    if not len(data.hidden_params.columns):
        raise ValueError("data must carry hidden_params to tell a model them, got none")
    columns = [str(c) for c in data.hidden_params.columns] if names is None else list(names)
    missing = sorted(set(columns) - {str(c) for c in data.hidden_params.columns})
    if missing:
        raise ValueError(f"names {missing} are not among the data's hidden parameters")
    values = data.hidden_params[columns].to_numpy(np.float32)
    repeated = np.repeat(values[:, None, :], data.observations.shape[1], axis=1)
    observations = np.concatenate([data.observations, repeated], axis=-1)
    names = [*data.observation_names, *columns]
    metadata = dict(data.metadata)
    if "observation_periods" in metadata:  # the parameters are not periodic
        metadata["observation_periods"] = [*metadata["observation_periods"], *[0] * values.shape[1]]
    return TrajectoryDataset(
        observations,
        data.actions,
        data.hidden_params,
        data.lengths,
        observation_space=spaces.Box(-np.inf, np.inf, (observations.shape[-1],), np.float32),
        action_space=data.action_space,
        metadata=metadata,
        observation_names=names if len(set(names)) == len(names) else None,
    )


def told_model(
    world_model: RecurrentWorldModel, data: TrajectoryDataset, names: Sequence[str] | None = None
) -> MLPWorldModel:
    """
    An unfitted stateless model told the hidden parameters (:func:`told_data`), with the world
    model's decoder and budget (:meth:`MLPWorldModel.matching`, seed 0): fit it on
    ``told_data(train, names)``.

    :param world_model: the run's stateful world model
    :param data: labelled trajectories (for the number of parameters)
    :param names: the parameters it is told (default: all)
    :return: the model
    """
    n = data.obs_dim + (len(data.hidden_params.columns) if names is None else len(names))
    model = MLPWorldModel.matching(world_model, seed=0)
    return model.set_params(observation_space=spaces.Box(-np.inf, np.inf, (n,), np.float32))


def normalised_errors(
    model: RecurrentWorldModel | MLPWorldModel, data: TrajectoryDataset, delta_std: np.ndarray
) -> np.ndarray:
    """Per state variable, the mean absolute one-step error over the valid transitions in
    units of ``delta_std`` (the first ``len(delta_std)`` entries: appended parameters left
    out; an entry that never changes keeps error 0)."""
    errors = prediction_errors(model, data)[..., : delta_std.size]
    return np.nanmean(errors.reshape(-1, delta_std.size), axis=0) / change_divisor(delta_std)


def parameter_value(
    stateless: MLPWorldModel,
    told: MLPWorldModel,
    time_invariant: RecurrentWorldModel,
    held_out: TrajectoryDataset,
    names: Sequence[str] | None = None,
) -> pd.DataFrame:
    """
    The value of the hidden parameters to the one-step loss, on held-out trajectories: per
    state variable and in ``all`` (their mean), the errors of the stateless model, of the
    stateless model told the parameters and of the time-invariant world model, in units of
    each variable's change sd; ``oracle_gain`` (stateless / told: what knowing them is worth),
    ``memory_gain`` (stateless / time-invariant: what the memory gets) and ``recovered`` (the
    share of the told model's drop in error that the memory achieves).

    :param stateless: a fitted stateless model
    :param told: a fitted stateless model told the parameters (:func:`told_model`)
    :param time_invariant: the fitted time-invariant world model
    :param held_out: labelled trajectories none of them trained on
    :param names: the parameters ``told`` was told (default: all)
    :return: the table (:data:`PARAMETER_VALUE_COLUMNS`; ``attrs["n_trajectories"]``)
    """
    delta_std = np.asarray(stateless.delta_std_, dtype=np.float64)
    table = _gain_table(
        {
            "stateless": normalised_errors(stateless, held_out, delta_std),
            "told": normalised_errors(told, told_data(held_out, names), delta_std),
            "time_invariant": normalised_errors(time_invariant, held_out, delta_std),
        },
        held_out.observation_names,
    )
    with np.errstate(divide="ignore", invalid="ignore"):
        table["memory_gain"] = table["stateless"] / table["time_invariant"]
        drop = table["stateless"] - table["told"]
        table["recovered"] = (table["stateless"] - table["time_invariant"]) / drop
    table = table.reset_index()[list(PARAMETER_VALUE_COLUMNS)]
    table.attrs["n_trajectories"] = len(held_out)
    return table


def _gain_table(errors: Mapping[str, np.ndarray], variables: Sequence[str]) -> pd.DataFrame:
    """The errors per variable (``stateless``, ``told``, ...), their mean as row ``all``, and
    ``oracle_gain`` (stateless / told)."""
    table = pd.DataFrame(dict(errors), index=pd.Index(list(variables), name="variable"))
    table.loc["all"] = table.mean()
    with np.errstate(divide="ignore", invalid="ignore"):
        table["oracle_gain"] = table["stateless"] / table["told"]
    return table


def parameter_gains(
    stateless: MLPWorldModel, told: Mapping[str, MLPWorldModel], held_out: TrajectoryDataset
) -> pd.DataFrame:
    """
    The oracle gain of each hidden parameter told alone (with several, one may barely act
    while another carries the joint gain): per parameter, the gain in all variables and on the
    variable it helps most. The stateless model's errors are computed once for all.

    :param stateless: a fitted stateless model
    :param told: parameter -> a fitted stateless model told that parameter only
    :param held_out: labelled trajectories none of them trained on
    :return: columns ``parameter``, ``oracle_gain``, ``variable``, ``variable_gain``
    """
    delta_std = np.asarray(stateless.delta_std_, dtype=np.float64)
    base = normalised_errors(stateless, held_out, delta_std)
    rows = []
    for name, model in told.items():
        errors = normalised_errors(model, told_data(held_out, [name]), delta_std)
        gains = _gain_table({"stateless": base, "told": errors}, held_out.observation_names)
        per_variable = gains.drop(index="all")["oracle_gain"].dropna()
        best = str(per_variable.idxmax()) if len(per_variable) else ""
        rows.append(
            {
                "parameter": name,
                "oracle_gain": float(gains.loc["all", "oracle_gain"]),
                "variable": best,
                "variable_gain": float(per_variable.max()) if best else float("nan"),
            }
        )
    return pd.DataFrame(rows, columns=["parameter", "oracle_gain", "variable", "variable_gain"])
