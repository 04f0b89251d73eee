"""``experiments/probe_choice.py``: the kNN and linear probes and the features' shift per
parameter, end to end in ``--quick`` mode on a finished (quick) run, and the shift on
hand-made features (the linear probe's own tests are in ``test_probe.py``)."""

import numpy as np
import pandas as pd
import pytest
from env_helpers import load_experiment


def test_shift_on_hand_made_features():
    module = load_experiment("probe_choice")
    rng = np.random.default_rng(0)
    params = pd.DataFrame({"a": rng.uniform(0, 1, 300), "b": rng.uniform(-20, 20, 300)})
    task_a = {"kind": "regression", "low": 0.0, "high": 1.0}
    task_b = {"kind": "regression", "low": -20.0, "high": 20.0}
    # features: a at scale 2, b at scale 0.5 (per prior range), plus a little noise
    features = np.column_stack([2.0 * params["a"], 0.5 * params["b"] / 40.0])
    features += rng.normal(0, 1e-3, features.shape)
    shift = module.shifts(features, params, {"a": task_a, "b": task_b})
    assert shift["a"] == pytest.approx(2.0, rel=0.01)
    assert shift["b"] == pytest.approx(0.5, rel=0.01)


def test_quick_mode_writes_the_probe_tables(quick_run, tmp_path, capsys):
    run = quick_run
    out = tmp_path / "out"
    assert load_experiment("probe_choice").main([str(run), "--quick", "--out", str(out)]) == 0
    table = pd.read_csv(out / "probe_choice.csv")
    assert set(table["probe"]) == {"knn", "knn_standardised", "linear"}
    assert set(table["features"]) == {"Baseline", "Time-Invariant", "Time-Invariant + Embedding"}
    assert table["mean"].between(0, 1).all() and table["knn_floor"].between(0, 1).all()
    shift = pd.read_csv(out / "probe_shift.csv")
    assert set(shift["parameter"]) == {"gravity_scale"} and (shift["shift"] >= 0).all()
    assert "knn_standardised" in capsys.readouterr().out
