"""``experiments/state_effect_null.py``: the state effects with the hidden parameter held run
end to end in ``--quick`` mode on a finished (quick) run."""

import pandas as pd
import pytest
from env_helpers import load_experiment

from sb3_hiddenparam.pipeline import default_config, run_pipeline


def test_quick_mode_compares_the_run_with_the_held_parameter(tmp_path, capsys):
    run = tmp_path / "run"
    run_pipeline(default_config("HP-MountainCar-v0", quick=True), run, progress_bar=False)
    module = load_experiment("state_effect_null")
    out = tmp_path / "out"
    assert module.main([str(run), "--quick", "--out", str(out)]) == 0
    null = pd.read_csv(out / "state_effect_null.csv")
    table = pd.read_csv(out / "state_effect_null_compare.csv").set_index("variable")
    assert list(table.index) == ["position", "velocity"]
    assert {"run_ratio", "null_ratio", "run_over_null"} <= set(table.columns)
    assert (table["null_ratio"] > 0).all()
    assert table["run_over_null"].to_numpy() == pytest.approx(
        (table["run_ratio"] / table["null_ratio"]).to_numpy()
    )
    assert set(null[null["group"] == "all"]["variable"]) == {"position", "velocity"}
    # held at the discrete prior's middle value
    printed = capsys.readouterr().out
    assert "with gravity_scale held at 1 " in printed
    assert "(one Time-Invariant (GRU) and one stateless model" in printed  # the run's model


def test_the_held_value_must_lie_in_the_prior():
    module = load_experiment("state_effect_null")
    task = {"kind": "classification", "classes": [0.75, 1.0, 1.25]}  # as config.json has it
    kwargs, held = module.held_env_kwargs({}, task, "gravity_scale", None)
    assert held == 1.0
    assert kwargs["hidden_param_range"]["gravity_scale"] == pytest.approx((1.0, 1.0 + 5e-7))
    with pytest.raises(ValueError, match=r"--value 2 lies outside gravity_scale's prior"):
        module.held_env_kwargs({}, task, "gravity_scale", 2.0)
