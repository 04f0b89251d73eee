"""The world models' ``precision``: float32 by default, bfloat16 mixed precision in the training
passes only (weights, predictions and validation losses stay float32), ``"auto"`` resolving by
the hardware, checked settings, archives and the pipeline's record of it."""

import ast
import subprocess
import sys

import numpy as np
import pytest
import torch as th

from sb3_hiddenparam import MLPWorldModel, TimeInvariantWorldModel
from sb3_hiddenparam.models.precision import (
    check_precision,
    native_bfloat16,
    resolve_precision,
    training_autocast,
)
from sb3_hiddenparam.pipeline import PipelineConfig, default_config

CPU = th.device("cpu")
SMALL = {"hidden_size": 4, "decoder_sizes": (8,), "n_epochs": 2, "progress_bar": False}


def test_auto_resolves_by_the_hardware_and_float32_is_the_models_default():
    expected = "bfloat16" if native_bfloat16(CPU) else "float32"
    assert resolve_precision("auto", CPU) == expected
    assert resolve_precision("float32", CPU) == "float32"
    assert resolve_precision("bfloat16", CPU) == "bfloat16"
    assert resolve_precision("auto", th.device("cuda")) == "float32"  # never chosen on a GPU
    assert TimeInvariantWorldModel().precision == "float32"
    assert MLPWorldModel().precision == "float32"


def test_auto_is_float32_on_a_cpu_without_bfloat16_instructions(monkeypatch, request):
    for name in ("_is_avx512_bf16_supported", "_is_amx_tile_supported"):
        monkeypatch.setattr(th.cpu, name, lambda: False, raising=False)
    native_bfloat16.cache_clear()  # the answer is cached per process: ask this "CPU" again
    request.addfinalizer(native_bfloat16.cache_clear)  # and the real one after
    assert not native_bfloat16(CPU)
    assert resolve_precision("auto", CPU) == "float32"
    with training_autocast("auto", CPU):
        assert not th.is_autocast_enabled("cpu")


def test_the_autocast_context_is_bfloat16_only_when_asked():
    with training_autocast("bfloat16", CPU):
        assert th.get_autocast_dtype("cpu") == th.bfloat16 and th.is_autocast_enabled("cpu")
    with training_autocast("float32", CPU):
        assert not th.is_autocast_enabled("cpu")


@pytest.mark.parametrize("bad", ["fp16", "float64", 16, None])
def test_a_bad_precision_names_the_field_and_the_choices(bad):
    with pytest.raises(ValueError, match=r"precision must be one of \('float32', 'bfloat16'"):
        check_precision(bad)
    with pytest.raises(ValueError, match="precision must be one of"):
        TimeInvariantWorldModel(precision=bad)
    with pytest.raises(ValueError, match=r"PipelineConfig\.precision"):
        PipelineConfig(env_id="HP-MountainCar-v0", precision=bad)


def test_bfloat16_training_keeps_float32_weights_and_outputs_and_is_deterministic(
    hp_data, tmp_path
):
    fitted = [
        TimeInvariantWorldModel(precision=p, **SMALL).fit(hp_data)
        for p in ("bfloat16", "bfloat16", "float32")
    ]
    first, again, full = fitted
    assert all(p.dtype == th.float32 for p in first.network.parameters())
    np.testing.assert_array_equal(first.history_.to_numpy(), again.history_.to_numpy())
    assert not np.array_equal(first.history_.to_numpy(), full.history_.to_numpy())
    assert np.isfinite(first.history_.to_numpy(dtype=float)).all()
    memory = first.memory(hp_data)
    assert memory.dtype == np.float32
    first.save(tmp_path / "wm")
    loaded = TimeInvariantWorldModel.load(tmp_path / "wm")
    assert loaded.precision == "bfloat16"
    np.testing.assert_array_equal(loaded.memory(hp_data), memory)


#: Fits two bfloat16 models side by side three times, then one alone, and prints the last
#: validation loss of each (in a fresh interpreter: the race below showed there, not in pytest's
#: process).
SIDE_BY_SIDE = """
import gym_hp_envs
from sb3_hiddenparam import TimeInvariantWorldModel, collect_trajectories
from sb3_hiddenparam.models.concurrency import fit_concurrently, torch_threads
data = collect_trajectories("HP-MountainCar-v0", 200, 20, seed=0, progress_bar=False)
settings = dict(hidden_size=16, decoder_sizes=(32,), n_epochs=2, batch_size=32, progress_bar=False,
                precision="bfloat16")
fitted = []
for _ in range(3):
    pair = [TimeInvariantWorldModel(**settings) for _ in range(2)]
    with torch_threads(2):
        fit_concurrently(pair, data)
    fitted += pair
with torch_threads(1):
    fitted.append(TimeInvariantWorldModel(**settings).fit(data))
print([float(m.history_["val_loss"].iloc[-1]).hex() for m in fitted])
"""


def test_bfloat16_fits_side_by_side_are_the_fit_alone():
    """Two bfloat16 fits in threads at once give the fit alone, bit for bit (with autocast's
    cast cache on they did not)."""
    done = subprocess.run(
        [sys.executable, "-c", SIDE_BY_SIDE], capture_output=True, text=True, check=True
    )
    losses = ast.literal_eval(done.stdout.strip().splitlines()[-1])
    assert len(losses) == 7 and len(set(losses)) == 1, losses


def test_the_stateless_model_matches_the_world_models_precision(hp_data):
    world_model = TimeInvariantWorldModel(precision="bfloat16", **SMALL).fit(hp_data)
    stateless = MLPWorldModel.matching(world_model).fit(hp_data)
    assert stateless.precision == "bfloat16"
    assert stateless.predict(hp_data.observations[:, 0], hp_data.actions[:, 0]).dtype == np.float32


def test_the_pipeline_passes_it_on_and_old_runs_read_as_float32():
    config = default_config("HP-MountainCar-v0", quick=True, overrides={"precision": "bfloat16"})
    assert config.world_model_kwargs()["precision"] == "bfloat16"
    saved = {k: v for k, v in config.to_dict().items() if k != "precision"}
    assert PipelineConfig.from_saved(saved).precision == "float32"
    assert PipelineConfig.from_saved(config.to_dict()).precision == "bfloat16"
