"""``experiments/parameter_loss_value.py``: the loss value of the hidden parameters runs end to
end in ``--quick`` mode, and appending the parameters (``told_data``) gives the told model its
input."""

import numpy as np
import pandas as pd
import pytest
from env_helpers import run_experiment

from sb3_hiddenparam import collect_trajectories
from sb3_hiddenparam.analysis.parameter_value import told_data


def test_told_data_appends_each_trajectory_s_values():
    data = collect_trajectories("HP-PuckPush-v0", 6, 5, seed=0, progress_bar=False)
    told = told_data(data)
    assert told.observations.shape == (6, 6, 12)
    np.testing.assert_array_equal(told.observations[..., :10], data.observations)
    values = data.hidden_params[["puck_mass", "table_friction"]].to_numpy(np.float32)
    np.testing.assert_array_equal(told.observations[:, 3, 10:], values)
    np.testing.assert_array_equal(told.observations[:, 0, 10:], told.observations[:, -1, 10:])
    assert told.observation_names[10:] == ("puck_mass", "table_friction")
    assert len(told.metadata["observation_periods"]) == 12
    with pytest.raises(ValueError, match="must carry hidden_params"):
        told_data(data[:2].__class__(data.observations, data.actions))


def test_quick_mode_writes_the_table(tmp_path):
    argv = ["--quick", "--configs", "puck_mass", "--out", str(tmp_path)]
    done = run_experiment("parameter_loss_value", argv)
    assert done.returncode == 0, done.stderr
    table = pd.read_csv(tmp_path / "loss_value.csv")
    assert list(table.variable)[-1] == "all" and len(table) == 11
    assert {"stateless", "told", "time_invariant", "oracle_gain", "memory_gain"} <= set(table)
    errors = table.set_index("variable")[["stateless", "told", "time_invariant"]]
    # the goal never changes within an episode: every model predicts it exactly
    goal = ["goal x", "goal y"]
    assert (errors.loc[goal] == 0).all().all()
    assert (errors.drop(index=goal) > 0).all().all()
    bad = run_experiment("parameter_loss_value", ["--configs", "moon_car"])
    assert bad.returncode == 2 and "unknown ['moon_car']" in bad.stderr


def _value_table(stateless: float, told: float, time_invariant: float) -> pd.DataFrame:
    table = pd.DataFrame(
        {
            "variable": ["x", "all"],
            "stateless": [stateless] * 2,
            "told": [told] * 2,
            "time_invariant": [time_invariant] * 2,
        }
    )
    table["oracle_gain"] = table["stateless"] / table["told"]
    table["memory_gain"] = table["stateless"] / table["time_invariant"]
    table["recovered"] = (table["stateless"] - table["time_invariant"]) / (
        table["stateless"] - table["told"]
    )
    return table


@pytest.mark.parametrize(
    ("errors", "verdict"),
    [
        ((1.0, 0.97, 0.97), "Below 1.1: the hidden parameters barely act"),
        ((1.0, 0.5, 0.95), "the time-invariant memory recovers only 0.10 of it"),
        ((1.0, 0.5, 0.55), "Knowing them pays: what the memory recovers of it"),
        ((1.0, 0.9, 0.6), "its memory keeps more than the hidden parameters"),
    ],
)
def test_the_report_s_verdict_follows_the_gains(errors, verdict):
    from sb3_hiddenparam.pipeline.sections import parameter_value_lines

    gains = pd.DataFrame(
        {"parameter": ["a", "b"], "oracle_gain": [1.02, 2.0], "variable": "x", "variable_gain": 2}
    )
    text = " ".join(parameter_value_lines(_value_table(*errors), 500, gains))
    assert "## Can this be learned here" in text and verdict in text
    assert "on 500 held-out trajectories" in text
    assert "a 1.02 (most on x, 2.00), b 2.00" in text and "a barely acts alone" in text
    assert parameter_value_lines(pd.DataFrame(), 500) == []
