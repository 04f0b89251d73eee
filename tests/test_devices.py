"""The device choice: ``"cpu"``, ``"auto"`` resolving to the CPU without CUDA, a clear error for
a device that is not there (models, ``PipelineConfig.device``, ``hp-analyze run --device``), and
``scripts/gpu_check.sh``."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch as th
from env_helpers import run_script

from sb3_hiddenparam import MLPWorldModel, TimeInvariantWorldModel
from sb3_hiddenparam.models import check_device
from sb3_hiddenparam.pipeline import PipelineConfig, default_config
from sb3_hiddenparam.pipeline.cli import main

ROOT = Path(__file__).resolve().parents[1]
NO_CUDA = not th.cuda.is_available()


def test_cpu_and_auto_resolve_here():
    assert check_device("cpu") == th.device("cpu")
    assert check_device(th.device("cpu")) == th.device("cpu")
    assert check_device("auto") == th.device("cuda" if th.cuda.is_available() else "cpu")


@pytest.mark.skipif(not NO_CUDA, reason="this machine has CUDA: the missing-device error is moot")
@pytest.mark.parametrize("device", ["cuda", "cuda:0", "cuda:3", th.device("cuda")])
def test_a_cuda_device_that_is_not_there_is_an_error_not_a_fallback(device):
    with pytest.raises(ValueError, match=r"device '.*' is not there: this machine has no CUDA"):
        check_device(device)
    with pytest.raises(ValueError, match="is not there"):
        TimeInvariantWorldModel(device=device)
    with pytest.raises(ValueError, match="is not there"):
        MLPWorldModel(device=device)


def test_a_model_without_a_device_uses_auto(hp_data):
    model = TimeInvariantWorldModel(hidden_size=4, decoder_sizes=(8,), n_epochs=1)
    assert model.device == check_device("auto")
    model.fit(hp_data)
    assert next(model.network.parameters()).device.type == model.device.type


def test_the_pipelines_device_is_a_checked_setting():
    config = default_config("HP-MountainCar-v0", quick=True)
    assert config.device == "auto" and config.world_model_kwargs()["device"] == "auto"
    assert default_config("HP-MountainCar-v0", overrides={"device": "cuda:1"}).device == "cuda:1"
    with pytest.raises(ValueError, match=r"PipelineConfig.device must be 'auto', 'cpu', 'cuda'"):
        PipelineConfig(env_id="HP-MountainCar-v0", device="gpu")


@pytest.mark.skipif(not NO_CUDA, reason="this machine has CUDA")
def test_run_device_cuda_stops_before_anything_is_written(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["run", "--env", "HP-MountainCar-v0", "--quick", "--device", "cuda", "--out", str(out)]
    assert main([*argv, "--no-progress"]) == 2
    assert "device 'cuda' is not there" in capsys.readouterr().err
    assert not out.exists()


QUICK_NO_UNDERSTANDING = ("--quick", "--set", "n_stateless_seeds=0")


def _gpu_check(out: Path, **env: str) -> subprocess.CompletedProcess:
    python = sys.executable
    return subprocess.run(
        # the understanding stage left out: the script times whatever stages the runs have
        ["bash", str(ROOT / "scripts" / "gpu_check.sh"), str(out), *QUICK_NO_UNDERSTANDING],
        cwd=ROOT,
        env={**os.environ, "PY": python, "OMP_NUM_THREADS": "1", **env},  # one core, as a worker
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.mark.skipif(not NO_CUDA, reason="this machine has CUDA: the check would run")
def test_gpu_check_says_it_was_not_run_without_a_gpu(tmp_path):
    done = _gpu_check(tmp_path / "check")
    assert done.returncode == 3
    assert "no CUDA device here" in done.stdout and "not run" in done.stdout
    assert not (tmp_path / "check").exists()


def test_gpu_check_compares_the_stage_times_and_tables(tmp_path):
    """The script's own path, with the CPU standing in for the GPU (both runs on the CPU), in
    this process."""
    out = tmp_path / "check"
    done = run_script("scripts/gpu_check.py", [out, "cpu", *QUICK_NO_UNDERSTANDING])
    assert done.returncode == 0, done.stdout + done.stderr
    assert "Stage times" in done.stdout and "fit: time_invariant_world_model" in done.stdout
    assert "Time-Invariant + Embedding" in done.stdout
    for folder in ("accelerator", "cpu"):
        assert (out / folder / "timings.csv").is_file()
        assert "(mean ± sd over seeds)" in (out / f"{folder}.log").read_text()  # its printout


def test_gpu_check_sh_hands_the_runs_to_the_python_script(tmp_path):
    """Past the CUDA check, the shell script runs ``gpu_check.py`` with the folder, the device
    and the extra options (``PY=echo`` prints the command instead of running it)."""
    done = _gpu_check(tmp_path / "check", GPU_CHECK_DEVICE="cpu", PY="echo")
    assert done.returncode == 0, done.stderr
    script = ROOT / "scripts" / "gpu_check.py"
    expected = [str(script), str(tmp_path / "check"), "cpu", *QUICK_NO_UNDERSTANDING]
    assert done.stdout.split() == expected
