"""``experiments/told_model_budget.py``: the told model's error per decoder and budget, end to
end in ``--quick`` mode."""

import pandas as pd
import pytest
from env_helpers import load_experiment


def test_quick_mode_writes_one_error_per_variant_and_variable(tmp_path):
    module = load_experiment("told_model_budget")
    table = module.main(["--quick", "--config", "puck_tow_mass", "--out", str(tmp_path)])
    saved = pd.read_csv(tmp_path / "told_model_budget.csv")
    assert len(saved) == len(table) == len(module.VARIANTS) * 11  # 10 variables and "all"
    assert saved["variant"].nunique() == len(module.VARIANTS)
    assert "[512, 512, 512]" in " ".join(saved["variant"])
    assert (saved["error"] >= 0).all() and saved["error"].notna().all()
    for _, part in saved.groupby("variant"):
        rows = part.set_index("variable")["error"]
        assert rows["all"] == pytest.approx(rows.drop("all").mean(), rel=1e-9)
