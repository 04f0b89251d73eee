"""``experiments/uav_capped_regime.py``: the capped-thrust steps are found as the env caps them,
and the script runs end to end in ``--quick`` mode on a finished (quick) HP-UAV-v0 run."""

import numpy as np
import pandas as pd
from env_helpers import load_experiment

from sb3_hiddenparam import collect_trajectories
from sb3_hiddenparam.pipeline import default_config, run_pipeline


def test_capped_steps_are_the_cold_packs_and_both_parameters_are_read():
    module = load_experiment("uav_capped_regime")
    kwargs = {"hidden": "ambient_temperature"}
    data = collect_trajectories("HP-UAV-v0", 200, 30, seed=3, env_kwargs=kwargs, progress_bar=False)
    capped = module.capped_steps(data)
    assert capped.shape == data.actions.shape[:2]
    assert not capped[~data.transition_mask].any()
    temperature = data.hidden_params["ambient_temperature"].to_numpy()
    per_trajectory = capped.any(axis=1)
    assert per_trajectory.any() and not per_trajectory[temperature > 5].any()
    params = module.uav_parameters(data)
    np.testing.assert_allclose(params["ambient_temperature"], temperature)
    np.testing.assert_allclose(params["payload_mass"], data.observations[:, 0, 13], rtol=1e-6)


def test_quick_mode_writes_the_regime_table(tmp_path, capsys):
    config = default_config("HP-UAV-v0", quick=True)
    config.env_kwargs = {"hidden": "ambient_temperature"}
    run = tmp_path / "run"
    run_pipeline(config, run, progress_bar=False)
    out = tmp_path / "out"
    assert load_experiment("uav_capped_regime").main([str(run), "--quick", "--out", str(out)]) == 0
    table = pd.read_csv(out / "capped_regime.csv")
    assert set(table["model"]) == {"time_invariant", "baseline", "told_mlp"}
    assert set(table["regime"]) == {"capped", "not capped"}
    assert (table["n_transitions"] >= 0).all()
    share = pd.read_csv(out / "capped_share.csv")
    assert list(share["octile"].astype(str)) == ["all", *map(str, range(1, 9))]
    assert share["capped_share"].between(0, 1).all()
    assert "capped" in capsys.readouterr().out
