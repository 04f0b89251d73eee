"""``experiments/state_effect_seeds.py``: the state effects with the GRU's seed varied too run
end to end in ``--quick`` mode on a finished (quick) run."""

import pandas as pd
from env_helpers import load_experiment

from sb3_hiddenparam.pipeline import default_config, run_pipeline


def test_quick_mode_pools_gru_and_stateless_seeds(tmp_path, capsys):
    run = tmp_path / "run"
    run_pipeline(default_config("HP-MountainCar-v0", quick=True), run, progress_bar=False)
    module = load_experiment("state_effect_seeds")
    out = tmp_path / "out"
    assert module.main([str(run), "--quick", "--seeds", "0", "1", "--out", str(out)]) == 0
    pooled = pd.read_csv(out / "state_effect_seeds.csv")
    per_seed = pd.read_csv(out / "state_effect_seeds_per_seed.csv")
    assert sorted(set(per_seed["seed"])) == [0, 1]
    overall = pooled[pooled["group"] == "all"].set_index("variable")
    assert list(overall.index) == ["position", "velocity"]
    assert (overall["n_seeds"] == 2).all()
    assert (overall["ratio_low"] <= overall["ratio"]).all()
    assert (overall["ratio"] <= overall["ratio_high"]).all()
    printed = capsys.readouterr().out
    assert "GRU and stateless seeds [0, 1] paired" in printed
    assert "run: GRU seed 0 only" in printed
