"""scripts/auto_vs_preset.py: the automatic settings next to the preset, from two runs."""

from __future__ import annotations

import json

import pandas as pd
import pytest
from env_helpers import copy_run, load_script

from sb3_hiddenparam.pipeline import default_config, run_pipeline


def test_auto_next_to_the_preset(quick_run, tmp_path):
    script = load_script("scripts/auto_vs_preset.py")
    preset, auto = quick_run, tmp_path / "auto"
    config = default_config("HP-MountainCar-v0", quick=True, auto=True)
    run_pipeline(config, auto, progress_bar=False)
    csv = tmp_path / "table.csv"
    assert script.main([f"{preset}:{auto}", "--csv", str(csv)]) == 0
    table = pd.read_csv(csv)
    assert list(table["features"]) == ["Baseline", "Time-Invariant", "Time-Invariant + Embedding"]
    assert (table["auto - preset"] == (table["auto"] - table["preset"]).round(3)).all()
    assert table["auto settings"].str.contains("patience 10").all()
    other = copy_run(preset, tmp_path / "other")  # the same run, said to be of seed 1
    meta = json.loads((other / "config.json").read_text())
    meta["config"]["seed"] = 1
    (other / "config.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="other seeds"):
        script.compare(preset, other)
    with pytest.raises(SystemExit):
        script.main([str(preset)])
