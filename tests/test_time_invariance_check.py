"""The time-invariance check (``PipelineConfig.time_invariance_limit``, set by ``--auto``): the
time-invariant model is fitted again without the ordinary loss when its permuted validation loss
is too far above the ordinary one, the fit with the lower permuted loss is kept, the report says
so, and an unfinished run reuses the refit."""

import dataclasses
import json

import pandas as pd
import pytest

from sb3_hiddenparam.pipeline import RunFolder, default_config, run_pipeline
from sb3_hiddenparam.pipeline.run import permuted_loss_ratio
from sb3_hiddenparam.pipeline.run_folder import TIME_INVARIANT_REFIT


def quick_config(limit):
    config = default_config("HP-MountainCar-v0", quick=True)
    return dataclasses.replace(
        config, n_eval_seeds=1, n_stateless_seeds=0, time_invariance_limit=limit
    )


def test_the_ratio_is_read_at_the_kept_epoch(ti_model):
    history = ti_model.history_.set_index("epoch")
    row = history.loc[ti_model.best_epoch_]
    assert permuted_loss_ratio(ti_model) == pytest.approx(row.val_loss_permuted / row.val_loss)


def test_the_limit_is_checked():
    with pytest.raises(ValueError, match="time_invariance_limit"):
        quick_config(0.0)


def test_a_ratio_within_the_limit_keeps_the_fit(tmp_path):
    result = run_pipeline(quick_config(1e6), tmp_path, progress_bar=False)
    assert TIME_INVARIANT_REFIT not in result.stages
    check = json.loads((tmp_path / "config.json").read_text())["time_invariance"]
    assert check == {
        "limit": 1e6,
        "ratio": pytest.approx(permuted_loss_ratio(result.time_invariant)),
    }
    assert "limit 1e+06): kept." in (tmp_path / "report.md").read_text()


def test_a_ratio_above_the_limit_refits_without_the_ordinary_loss(tmp_path, monkeypatch):
    with monkeypatch.context() as patch:
        patch.setattr(RunFolder, "finish", lambda self: None)  # as if stopped at the very end
        before = run_pipeline(quick_config(1e-6), tmp_path, progress_bar=False)
    assert before.stages[TIME_INVARIANT_REFIT] == "fitted"
    meta = json.loads((tmp_path / "config.json").read_text())
    check = meta["time_invariance"]
    refit = RunFolder(tmp_path).checkpoints / f"{TIME_INVARIANT_REFIT}.safetensors"
    assert refit.is_file() and not refit.with_suffix(".checkpoint.safetensors").exists()
    kept_refit = check["refit_val_loss_permuted"] < check["val_loss_permuted"]
    assert check["kept"] == ("refit" if kept_refit else "first")
    assert before.time_invariant.ordinary_loss_weight == (0.0 if kept_refit else 1.0)
    assert before.embedder.world_model is before.time_invariant  # fitted on the kept model
    assert f"fit: {TIME_INVARIANT_REFIT}" in pd.read_csv(tmp_path / "timings.csv")["part"].values
    assert "fitted again without the ordinary loss" in (tmp_path / "report.md").read_text()
    # the unfinished run's refit is reused, and the results are the same
    after = run_pipeline(quick_config(1e-6), tmp_path, progress_bar=False, resume=True)
    assert after.stages[TIME_INVARIANT_REFIT] == "reused"
    pd.testing.assert_frame_equal(after.results, before.results)
    assert not RunFolder(tmp_path).checkpoints.exists()
