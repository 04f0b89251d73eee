"""An interrupted fit or run loses no finished epoch: checkpoints, resume, and a killed run."""

import contextlib
import dataclasses
import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch as th

from sb3_hiddenparam import TimeInvariantWorldModel
from sb3_hiddenparam.io import load_archive
from sb3_hiddenparam.models.checkpoint import CHECKPOINT_KIND
from sb3_hiddenparam.pipeline import (
    CHECKPOINT_DIR,
    WORLD_MODELS,
    PipelineConfig,
    RunFolder,
    default_config,
    run_pipeline,
)
from sb3_hiddenparam.pipeline.cli import main

ENV_ID = "HP-MountainCar-v0"


class Interrupted(Exception):
    """Stands for a crash or a kill between epochs."""


class StopsAfter(TimeInvariantWorldModel):
    """A model whose fit is interrupted right after the checkpoint of epoch ``stop``."""

    stop = 2

    def _train_epoch(self, tensors, state, steps_per_epoch):
        if state.epoch == self.stop:
            raise Interrupted
        return super()._train_epoch(tensors, state, steps_per_epoch)


def make(cls, data, wm_kwargs, **changes):
    return cls(data.observation_space, data.action_space, **{**wm_kwargs, **changes})


def assert_same_weights(a: TimeInvariantWorldModel, b: TimeInvariantWorldModel) -> None:
    state_a, state_b = a.network.state_dict(), b.network.state_dict()
    assert state_a.keys() == state_b.keys()
    for name in state_a:
        assert th.equal(state_a[name], state_b[name]), name


@pytest.mark.parametrize(
    "changes",
    [{}, {"time_invariant": False}, {"invariant_size": 3, "ordinary_loss_weight": 0.0}],
    ids=["time-invariant", "baseline", "split-permuted-only"],
)
def test_resumed_fit_is_bit_identical(hp_data, wm_kwargs, tmp_path, changes):
    """4 epochs straight == 2 epochs, a checkpoint, and a new model resuming from it."""
    path = tmp_path / "fit.checkpoint.safetensors"
    straight = make(TimeInvariantWorldModel, hp_data, wm_kwargs, n_epochs=4, **changes)
    straight.fit(hp_data)
    interrupted = make(StopsAfter, hp_data, wm_kwargs, n_epochs=4, **changes)
    with pytest.raises(Interrupted):
        interrupted.fit(hp_data, checkpoint_path=path)
    assert not interrupted.__sklearn_is_fitted__()  # the checkpoint holds what was done
    _, metadata = load_archive(path, CHECKPOINT_KIND)
    assert metadata["epoch"] == 2 and len(metadata["history"]) == 2
    resumed = make(TimeInvariantWorldModel, hp_data, wm_kwargs, n_epochs=4, **changes)
    assert resumed.fit(hp_data, resume_from=path, checkpoint_path=path) is resumed
    assert_same_weights(resumed, straight)
    pd.testing.assert_frame_equal(resumed.history_, straight.history_)
    for name in ("obs_mean_", "obs_std_", "delta_mean_", "delta_std_"):
        np.testing.assert_array_equal(getattr(resumed, name), getattr(straight, name))
    np.testing.assert_array_equal(resumed.memory(hp_data), straight.memory(hp_data))
    # the last checkpoint holds the finished fit: resuming from it trains no further
    assert load_archive(path, CHECKPOINT_KIND)[1]["epoch"] == 4
    again = make(TimeInvariantWorldModel, hp_data, wm_kwargs, n_epochs=4, **changes)
    assert_same_weights(again.fit(hp_data, resume_from=path), straight)


def test_an_uninterrupted_checkpointed_fit_changes_nothing(hp_data, wm_kwargs, ti_model, tmp_path):
    model = make(TimeInvariantWorldModel, hp_data, wm_kwargs, seed=0)
    model.fit(hp_data, checkpoint_path=tmp_path / "c.safetensors", checkpoint_every=1)
    assert_same_weights(model, ti_model)
    pd.testing.assert_frame_equal(model.history_, ti_model.history_)


@pytest.mark.parametrize("every, saved", [(1, [1, 2, 3]), (2, [2, 3]), (5, [3])])
def test_checkpoint_every(hp_data, wm_kwargs, tmp_path, monkeypatch, every, saved):
    """Checkpoints every ``checkpoint_every`` epochs, and always after the last one."""
    import sb3_hiddenparam.models.recurrent as world_model

    epochs = []
    real = world_model.save_checkpoint

    def record(path, model, state, digest):
        epochs.append(state.epoch)
        real(path, model, state, digest)

    monkeypatch.setattr(world_model, "save_checkpoint", record)
    model = make(TimeInvariantWorldModel, hp_data, wm_kwargs, n_epochs=3)
    model.fit(hp_data, checkpoint_path=tmp_path / "c.safetensors", checkpoint_every=every)
    assert epochs == saved
    assert [p.name for p in tmp_path.iterdir()] == ["c.safetensors"]  # no temporary files left


@pytest.fixture(scope="module")
def checkpoint(hp_data, wm_kwargs, tmp_path_factory) -> Path:
    """A checkpoint after 1 of 2 epochs of the tiny time-invariant model."""
    path = tmp_path_factory.mktemp("checkpoint") / "fit.checkpoint.safetensors"
    model = make(StopsAfter, hp_data, wm_kwargs)
    model.stop = 1
    with pytest.raises(Interrupted):
        model.fit(hp_data, checkpoint_path=path)
    return path


@pytest.mark.parametrize(
    "changes, named",
    [
        ({"hidden_size": 16}, "hidden_size=8 there, 16 here"),
        ({"n_epochs": 3}, "n_epochs=2 there, 3 here"),
        ({"learning_rate": 0.5, "seed": 1}, r"learning_rate=0.01 there, 0.5 here; seed=0"),
        ({"time_invariant": False}, "time_invariant=True there, False here"),
    ],
)
def test_a_checkpoint_of_another_model_is_refused(hp_data, wm_kwargs, checkpoint, changes, named):
    model = make(TimeInvariantWorldModel, hp_data, wm_kwargs, **changes)
    with pytest.raises(ValueError, match=f"other settings.*{named}"):
        model.fit(hp_data, resume_from=checkpoint)


def test_a_checkpoint_of_other_data_is_refused(hp_data, wm_kwargs, checkpoint):
    model = make(TimeInvariantWorldModel, hp_data, wm_kwargs)
    with pytest.raises(ValueError, match="other data"):
        model.fit(hp_data[:40], resume_from=checkpoint)


def test_a_checkpoint_of_another_env_is_refused(wm_kwargs, checkpoint):
    from sb3_hiddenparam import collect_trajectories

    pendulum = collect_trajectories("Pendulum-v1", 12, 3, progress_bar=False)
    model = make(TimeInvariantWorldModel, pendulum, wm_kwargs)
    with pytest.raises(ValueError, match=r"observation_space=.* there"):
        model.fit(pendulum, resume_from=checkpoint)


# ---------------------------------------------------------------------- the pipeline
def quick_config(**changes):
    return dataclasses.replace(default_config(ENV_ID, quick=True), n_eval_seeds=1, **changes)


def test_a_run_reuses_every_finished_stage(tmp_path, monkeypatch):
    """An unfinished run whose stages were all done (it stopped before writing the report):
    resuming reuses the data and the six models (the quick budget's two stateless ones and
    the one told the parameters included), and gives the same results."""
    first = tmp_path / "first"
    with monkeypatch.context() as patch:
        patch.setattr(RunFolder, "finish", lambda self: None)  # as if stopped at the very end
        before = run_pipeline(quick_config(), first, progress_bar=False)
    assert before.stages == {
        "collect": "collected",
        "baseline_world_model": "fitted",
        "time_invariant_world_model": "fitted",
        "embedder": "fitted",
        "mlp_world_model_seed0": "fitted",
        "mlp_world_model_seed1": "fitted",
        "told_world_model": "fitted",
    }
    folder = RunFolder(first)
    names = sorted(p.name for p in folder.checkpoints.iterdir())
    stateless = ["mlp_world_model_seed0.safetensors", "mlp_world_model_seed1.safetensors"]
    stateless.append("told_world_model.safetensors")
    assert names == sorted(
        ["config.json", "train_data.safetensors", "embedder.safetensors", *stateless]
        + [f"{name}.safetensors" for name in WORLD_MODELS]
    )  # fit checkpoints are removed once their model is saved
    after = run_pipeline(quick_config(), first, progress_bar=False, resume=True)
    assert set(after.stages.values()) == {"reused"}
    pd.testing.assert_frame_equal(after.results, before.results)
    pd.testing.assert_frame_equal(
        after.understanding.state_effects, before.understanding.state_effects
    )
    assert not folder.checkpoints.exists()


def test_resume_without_an_unfinished_run_starts_one(tmp_path):
    result = run_pipeline(
        quick_config(n_stateless_seeds=0), tmp_path, progress_bar=False, resume=True
    )
    assert result.stages["collect"] == "collected"
    assert set(result.stages.values()) == {"collected", "fitted"}


@pytest.mark.parametrize(
    ("env_id", "env_kwargs"),
    [
        ("HP-UAV-v0", {"hidden": ("payload_mass", "ambient_temperature")}),
        (ENV_ID, {"hidden_param_range": {"gravity_scale": (0.5, 1.5)}}),
    ],
)
def test_tuples_in_env_kwargs_resume(tmp_path, env_id, env_kwargs):
    """``config.json`` holds the tuples of ``env_kwargs`` as lists: the settings read back
    are the same settings (the resume check compares them)."""
    config = default_config(env_id, quick=True, env_kwargs=env_kwargs)
    folder = RunFolder(tmp_path)
    folder.checkpoints.mkdir(parents=True)
    folder.start(config)
    assert folder.prepare(config, resume=True)
    saved = json.loads(folder.pending_config.read_text())
    assert saved == config.to_dict()
    assert PipelineConfig.from_dict(saved) == config
    assert config.env_kwargs == env_kwargs  # what the env gets is left as given
    assert default_config(env_id, quick=True) != config


def test_a_new_run_removes_what_an_unfinished_one_left(tmp_path):
    folder = RunFolder(tmp_path)
    folder.start(quick_config(n_epochs=5))
    stale = folder.fit_checkpoint(WORLD_MODELS[0])
    stale.write_bytes(b"from an older run")
    leftover = folder.checkpoints / f".{stale.name}.abc123.tmp"  # an atomic write that was killed
    leftover.write_bytes(b"half")
    result = run_pipeline(quick_config(n_stateless_seeds=0), tmp_path, progress_bar=False)
    assert result.stages[WORLD_MODELS[0]] == "fitted" and not folder.checkpoints.exists()


def test_only_the_runs_own_files_are_removed(tmp_path):
    """A checkpoints/ folder of someone else's in the report folder keeps their files."""
    folder = RunFolder(tmp_path)
    theirs = folder.checkpoints / "ppo_100000_steps.zip"
    folder.checkpoints.mkdir()
    theirs.write_bytes(b"an SB3 checkpoint")
    run_pipeline(quick_config(n_stateless_seeds=0), tmp_path, progress_bar=False)
    assert sorted(p.name for p in folder.checkpoints.iterdir()) == [theirs.name]


# ---------------------------------------------------------------------- a killed run
#: Enough epochs that the world-model fits take a good half second, however loaded the machine.
N_EPOCHS = 60
ARGV = ["run", "--env", ENV_ID, "--quick", "--no-progress", "--set", f"n_epochs={N_EPOCHS}"]
ARGV += ["n_train=64", "n_eval_seeds=1", "n_stateless_seeds=0"]  # no understanding stage


def hp_analyze(out: Path) -> subprocess.Popen:
    """Start ``hp-analyze run`` in a subprocess, with one torch thread as in the tests."""
    return subprocess.Popen(
        [sys.executable, "-m", "sb3_hiddenparam", *ARGV, "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )


def kill_after_first_checkpoint(process: subprocess.Popen, checkpoints: list[Path]) -> None:
    """SIGKILL ``process`` a few epochs after the first of ``checkpoints`` appeared."""
    deadline = time.monotonic() + 120
    while not any(path.exists() for path in checkpoints) and process.poll() is None:
        if time.monotonic() > deadline:
            break
        time.sleep(0.002)
    time.sleep(0.05)  # an epoch takes about 10 ms
    process.send_signal(signal.SIGKILL)
    process.communicate(timeout=30)


def test_a_killed_run_resumes_to_the_same_results(tmp_path):
    """Kill ``hp-analyze run`` (SIGKILL, in a subprocess) once a world-model checkpoint exists,
    then run it again with ``--resume`` (in this process): the results are those of a run that
    was never interrupted (run in this process meanwhile), bit for bit."""
    out = tmp_path / "killed"
    checkpoints = [out / CHECKPOINT_DIR / f"{name}.checkpoint.safetensors" for name in WORLD_MODELS]
    killed = hp_analyze(out)
    watcher = threading.Thread(target=kill_after_first_checkpoint, args=(killed, checkpoints))
    watcher.start()
    with contextlib.redirect_stdout(io.StringIO()):
        assert main([*ARGV, "--out", str(tmp_path / "reference")]) == 0
    watcher.join()
    assert killed.returncode == -signal.SIGKILL, "the run ended before it was killed"

    # the kill left the finished stage, mid-fit checkpoints, and no report
    assert not (out / "results_per_seed.csv").exists() and not (out / "models").exists()
    assert (out / CHECKPOINT_DIR / "train_data.safetensors").is_file()
    epochs = [load_archive(p, CHECKPOINT_KIND)[1]["epoch"] for p in checkpoints if p.exists()]
    assert epochs and all(0 < epoch < N_EPOCHS for epoch in epochs), epochs

    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):  # resumed by another process: this one
        assert main([*ARGV, "--out", str(out), "--resume"]) == 0
    assert "collect reused" in stdout.getvalue() and "world_model resumed" in stdout.getvalue()
    for name in ("results_per_seed.csv", "results.csv", "training_history.csv"):
        assert (out / name).read_bytes() == (tmp_path / "reference" / name).read_bytes(), name
    left = sorted(p.name for p in (out / CHECKPOINT_DIR).glob("*"))
    assert not (out / CHECKPOINT_DIR).exists(), left  # a finished run leaves no checkpoints
    stages = json.loads((out / "config.json").read_text())["stages"]
    assert stages["collect"] == "reused" and "resumed" in stages.values()
    assert "Resumed run" in (out / "report.md").read_text()
