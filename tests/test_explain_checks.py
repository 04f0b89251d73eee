"""``hp-analyze explain --null --seeds``: the state effects with the hidden parameter held, and
pooled over the stateful model's seeds, on a finished (quick) run; into its report."""

import contextlib
import io
import json

import pandas as pd
import pytest
from env_helpers import copy_run, load_script

from sb3_hiddenparam.pipeline.cli import main
from sb3_hiddenparam.pipeline.explain import held_env_kwargs


def test_explain_checks_the_state_effects(quick_run, tmp_path):
    run = copy_run(quick_run, tmp_path / "run")
    printed = io.StringIO()
    argv = ["explain", str(run), "--null", "--seeds", "0", "1", "--no-progress"]
    with contextlib.redirect_stdout(printed):
        assert main(argv) == 0
    null = pd.read_csv(run / "state_effect_null.csv")
    table = pd.read_csv(run / "state_effect_null_compare.csv").set_index("variable")
    assert list(table.index) == ["position", "velocity"]
    assert {"run_ratio", "null_ratio", "run_over_null"} <= set(table.columns)
    assert (table["null_ratio"] > 0).all()
    assert table["run_over_null"].to_numpy() == pytest.approx(
        (table["run_ratio"] / table["null_ratio"]).to_numpy()
    )
    assert set(null[null["group"] == "all"]["variable"]) == {"position", "velocity"}
    pooled = pd.read_csv(run / "state_effect_seeds.csv")
    per_seed = pd.read_csv(run / "state_effect_seeds_per_seed.csv")
    assert sorted(set(per_seed["seed"])) == [0, 1]
    overall = pooled[pooled["group"] == "all"].set_index("variable")
    assert list(overall.index) == ["position", "velocity"] and (overall["n_seeds"] == 2).all()
    assert (overall["ratio_low"] <= overall["ratio"]).all()
    assert (overall["ratio"] <= overall["ratio_high"]).all()
    out = printed.getvalue()
    assert "With gravity_scale held at 1 " in out  # the discrete prior's middle value
    assert "Pooled over the stateful model's seeds [0, 1]" in out and "GRU seed 0 only" in out
    report = (run / "report.md").read_text()
    assert "## State effects with the parameter held" in report
    assert "the Time-Invariant (GRU) world model and a stateless one" in report
    assert "## State effects over the stateful model's seeds" in report
    # the docs table of the null check, from the run (here its own baseline, for the column)
    script = load_script("scripts/state_effect_null_table.py")
    written = tmp_path / "null.csv"
    with contextlib.redirect_stdout(io.StringIO()):
        assert script.main([f"{run}:{run}", "--csv", str(written)]) == 0
    docs = pd.read_csv(written).set_index("variable")
    assert list(docs.columns) == [
        "gravity scale: run", "held at 1", "run / null", "baseline GRU held"
    ]  # fmt: skip
    assert docs["held at 1"].to_dict() == table["null_ratio"].round(2).to_dict()
    assert docs["run / null"].to_dict() == table["run_over_null"].round(2).to_dict()
    assert docs["gravity scale: run"].is_monotonic_decreasing
    with pytest.raises(SystemExit):  # a run without the null check: named
        with contextlib.redirect_stderr(io.StringIO()):
            script.main([str(tmp_path / "nothing")])
    # the docs table of the stateful models (here the run stands in for its baseline twin)
    models = load_script("scripts/state_effect_models_table.py")
    written = tmp_path / "models.csv"
    with contextlib.redirect_stdout(io.StringIO()):
        assert models.main([f"{run}:{run}", "--csv", str(written)]) == 0
    rows = pd.read_csv(written).set_index("variable")
    effects = pd.read_csv(run / "state_effects.csv")
    effects = effects[effects["group"] == "all"].set_index("variable")
    assert list(rows.index) == list(effects.index) and rows["paper"].isna().all()
    assert rows["baseline GRU"].to_dict() == effects["ratio"].round(2).to_dict()
    other = tmp_path / "other"  # a "twin" with other settings than the run's: refused
    other.mkdir()
    meta = json.loads((run / "config.json").read_text())
    meta["config"]["n_epochs"] += 1
    (other / "config.json").write_text(json.dumps(meta))
    errors = io.StringIO()
    with pytest.raises(SystemExit), contextlib.redirect_stderr(errors):
        models.main([f"{run}:{other}"])
    assert "is not" in errors.getvalue() and "n_epochs=" in errors.getvalue()
    assert (
        rows["time-invariant GRU [95 % interval]"]
        .iloc[0]
        .startswith(f"{effects['ratio'].iloc[0]:.2f} [")
    )


def test_the_held_value_must_lie_in_the_prior():
    task = {"kind": "classification", "classes": [0.75, 1.0, 1.25]}  # as config.json has it
    kwargs, held = held_env_kwargs({}, task, "gravity_scale", None)
    assert held == 1.0
    assert kwargs["hidden_param_range"]["gravity_scale"] == pytest.approx((1.0, 1.0 + 5e-7))
    with pytest.raises(ValueError, match=r"the held value 2 lies outside gravity_scale's prior"):
        held_env_kwargs({}, task, "gravity_scale", 2.0)
