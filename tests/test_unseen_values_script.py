"""scripts/unseen_values.py: the features' distance against the parameter's, on values between
the training ones, from a run's saved models."""

from __future__ import annotations

import numpy as np
import pandas as pd
from env_helpers import load_script

from sb3_hiddenparam.pipeline import default_config, run_pipeline


def test_distance_correlations_of_a_quick_run(tmp_path, capsys):
    script = load_script("scripts/unseen_values.py")
    assert script.between_kwargs({}, {"g": {"kind": "classification", "classes": [0.5, 1.0]}}) == {
        "hidden_param_range": {"g": (0.5, 1.0)}
    }
    run = tmp_path / "mountain_car"
    run_pipeline(default_config("HP-MountainCar-v0", quick=True), run, progress_bar=False)
    csv = tmp_path / "unseen.csv"
    assert script.main([str(run), "--n-trajectories", "40", "--csv", str(csv)]) == 0
    table = pd.read_csv(csv)
    assert list(table["features"]) == ["Baseline", "Time-Invariant", "Time-Invariant + Embedding"]
    assert set(table["values"]) == {"between the training values"}
    assert np.isfinite(table["spearman"]).all() and (table["spearman"].abs() <= 1).all()
    assert "gravity_scale" in capsys.readouterr().out
