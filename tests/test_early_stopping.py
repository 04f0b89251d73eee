"""Early stopping of the recurrent world models (``patience``): where it stops, the weights it
keeps, its checkpoints, and the pipeline setting."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch as th

from sb3_hiddenparam import RecurrentWorldModel, TimeInvariantWorldModel, collect_trajectories
from sb3_hiddenparam.pipeline import PipelineConfig, default_config
from sb3_hiddenparam.pipeline.cli import main

#: Few trajectories, a high learning rate: the validation loss turns up within a few epochs.
SETTINGS = {"hidden_size": 16, "n_epochs": 80, "batch_size": 8, "learning_rate": 1e-2}


@pytest.fixture(scope="module")
def small_data():
    return collect_trajectories("HP-MountainCar-v0", 40, 10, seed=0, progress_bar=False)


class StopsAt(TimeInvariantWorldModel):
    """A fit interrupted right after the checkpoint of epoch 5."""

    def _train_epoch(self, tensors, state, steps_per_epoch):
        if state.epoch == 5:
            raise KeyboardInterrupt
        return super()._train_epoch(tensors, state, steps_per_epoch)


def _validation_loss(model: RecurrentWorldModel, data) -> float:
    _, val = model._validation_split(data, model.seed)
    return model._validation_losses(model._tensors(val))["val_loss_permuted"]


@pytest.mark.parametrize("patience", [2, 4])
def test_it_stops_after_patience_epochs_and_keeps_the_lowest_epoch(small_data, patience):
    model = TimeInvariantWorldModel(patience=patience, progress_bar=False, **SETTINGS)
    model.fit(small_data)
    history = model.history_
    lowest = int(history["val_loss_permuted"].idxmin()) + 1
    assert model.best_epoch_ == lowest < len(history) < SETTINGS["n_epochs"]
    assert len(history) == lowest + patience
    kept = _validation_loss(model, small_data)
    assert kept == pytest.approx(history["val_loss_permuted"].iloc[lowest - 1], rel=1e-6)


def test_the_baseline_watches_its_own_validation_loss(small_data):
    model = RecurrentWorldModel(patience=2, progress_bar=False, **SETTINGS).fit(small_data)
    assert model.best_epoch_ == int(model.history_["val_loss"].idxmin()) + 1


def test_without_patience_every_epoch_runs(small_data):
    settings = {**SETTINGS, "n_epochs": 6}
    model = TimeInvariantWorldModel(progress_bar=False, **settings).fit(small_data)
    assert model.patience is None and model.best_epoch_ == len(model.history_) == 6


def test_an_interrupted_early_stopping_fit_resumes_bit_for_bit(small_data, tmp_path):
    path = tmp_path / "fit.safetensors"
    straight = TimeInvariantWorldModel(patience=3, progress_bar=False, **SETTINGS).fit(small_data)
    interrupted = StopsAt(patience=3, progress_bar=False, **SETTINGS)
    with pytest.raises(KeyboardInterrupt):
        interrupted.fit(small_data, checkpoint_path=path)
    resumed = TimeInvariantWorldModel(patience=3, progress_bar=False, **SETTINGS)
    resumed.fit(small_data, resume_from=path, checkpoint_path=path)
    assert resumed.best_epoch_ == straight.best_epoch_
    assert len(resumed.history_) == len(straight.history_)
    for name, value in straight.network.state_dict().items():
        assert th.equal(value, resumed.network.state_dict()[name]), name
    # resuming a fit that had stopped runs no further epoch
    again = TimeInvariantWorldModel(patience=3, progress_bar=False, **SETTINGS)
    again.fit(small_data, resume_from=path)
    assert len(again.history_) == len(straight.history_)


def test_saved_models_keep_the_best_epoch_and_patience(small_data, tmp_path):
    model = TimeInvariantWorldModel(patience=2, progress_bar=False, **SETTINGS).fit(small_data)
    model.save(tmp_path / "model.safetensors")
    loaded = RecurrentWorldModel.load(tmp_path / "model.safetensors")
    assert loaded.best_epoch_ == model.best_epoch_ and loaded.patience == 2
    np.testing.assert_array_equal(loaded.memory(small_data[:3]), model.memory(small_data[:3]))


def test_patience_is_checked_and_reaches_the_world_models():
    with pytest.raises(ValueError, match="patience must be an integer >= 1, got 0"):
        TimeInvariantWorldModel(patience=0)
    with pytest.raises(ValueError, match=r"PipelineConfig\.patience must be an integer >= 1"):
        PipelineConfig(env_id="HP-MountainCar-v0", patience=0)
    config = default_config("HP-MountainCar-v0", overrides={"patience": 10})
    assert config.world_model_kwargs()["patience"] == 10
    assert default_config("HP-MountainCar-v0").world_model_kwargs()["patience"] is None


def test_auto_settings_follow_the_sizes_and_replace_the_preset():
    from sb3_hiddenparam.pipeline import auto_settings

    assert auto_settings(2, 1) == {
        "hidden_size": 32,
        "decoder_sizes": (64, 64),
        "batch_size": 64,
        "n_epochs": 30,
        "patience": 10,
        "precision": "float32",
        "time_invariance_limit": 1.4,
    }
    assert auto_settings(13, 4)["decoder_sizes"] == (256, 256)
    assert auto_settings(13, 4)["precision"] == "auto"
    assert auto_settings(23, 7)["hidden_size"] == 64
    config = default_config("HP-UAV-v0", auto=True)  # the preset's loss weight goes
    assert (config.patience, config.ordinary_loss_weight, config.n_epochs) == (10, 1.0, 30)
    assert config.horizon == 50 and config.decoder_sizes == (256, 256)
    quick = default_config("HP-MountainCar-v0", auto=True, quick=True)
    assert quick.patience == 10 and quick.hidden_size == 8


def test_cli_auto_runs(tmp_path):
    out = tmp_path / "run"
    argv = ["run", "--env", "Pendulum-v1", "--hidden", "m=uniform(0.5, 1.5)", "--auto"]
    assert main([*argv, "--quick", "--out", str(out), "--no-progress"]) == 0
    meta = json.loads((out / "config.json").read_text())
    assert meta["config"]["patience"] == 10
    assert meta["epochs"]["Time-Invariant"]["kept"] <= meta["epochs"]["Time-Invariant"]["trained"]
    assert "Early stopping (patience 10" in (out / "report.md").read_text()


def test_report_names_the_models_the_epoch_cap_ended():
    from sb3_hiddenparam.pipeline.report import _stopping_lines

    epochs = {
        "Baseline": {"trained": 30, "kept": 30},
        "Time-Invariant": {"trained": 30, "kept": 24},
    }
    text = "\n".join(_stopping_lines(epochs, 10, 30))
    assert "The epoch cap (30), not early stopping, ended Baseline:" in text
    assert "`--set n_epochs=60`" in text
    stopped = {
        "Baseline": {"trained": 18, "kept": 8},
        "Time-Invariant": {"trained": 30, "kept": 24},
    }
    assert "epoch cap" not in "\n".join(_stopping_lines(stopped, 10, 30))
    assert _stopping_lines(epochs, None, 30) == []
