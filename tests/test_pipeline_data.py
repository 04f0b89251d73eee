"""The pipeline on recorded data (``hp-analyze collect`` / ``run --data``) and on a user's SB3
policy file (``--policy``)."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
import torch
from safetensors import safe_open

import gym_hp_envs  # noqa: F401  (registers the HP-* envs)
from sb3_hiddenparam import TrajectoryDataset
from sb3_hiddenparam.data.policies import FilePolicy, load_policy_file
from sb3_hiddenparam.pipeline import datasets
from sb3_hiddenparam.pipeline.cli import main
from sb3_hiddenparam.pipeline.config import PipelineConfig, default_config
from sb3_hiddenparam.pipeline.explain import explain_run
from sb3_hiddenparam.pipeline.run import run_pipeline

ENV = "HP-MountainCar-v0"


def _tensors_and_metadata(path: Path) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    with safe_open(path, framework="numpy") as file:
        return {key: file.get_tensor(key) for key in file.keys()}, dict(file.metadata())


@pytest.fixture(scope="module")
def runs(tmp_path_factory, quick_run):
    """A quick run on the env (the shared one), the same run's collection saved, and the run on
    that file."""
    root = tmp_path_factory.mktemp("data_runs")
    config = default_config(ENV, quick=True)
    file = root / "collection.safetensors"
    n = datasets.save_collection(config, file)
    data_config = datasets.data_config(file, quick=True)
    data_run = run_pipeline(data_config, root / "data", progress_bar=False)
    return {"n": n, "file": file, "config": config, "env": quick_run, "data": data_run}


def test_collection_holds_the_training_data_then_the_evaluation_sets(runs):
    config, file = runs["config"], runs["file"]
    data = TrajectoryDataset.load(file)
    assert (
        runs["n"]
        == len(data)
        == config.n_train + config.n_eval_seeds * (config.n_labelled + config.n_test)
    )
    assert data.metadata[datasets.SPLIT_KEY] == {
        "train": config.n_train,
        "evaluation_sets": [[30, 10_000], [30, 10_001]],
    }
    train = datasets.training_data(config)
    np.testing.assert_array_equal(data.observations[: len(train)], train.observations)
    first_set = datasets.evaluation_sets(config)[0]
    np.testing.assert_array_equal(
        data.observations[len(train) : len(train) + len(first_set)], first_set.observations
    )


def test_data_run_fits_the_same_models_and_scores_as_the_env_run(runs):
    env_dir, data_dir = runs["env"], runs["data"].out_dir
    files = sorted(path.name for path in (env_dir / "models").glob("*.safetensors"))
    assert files == sorted(path.name for path in (data_dir / "models").glob("*.safetensors"))
    assert len(files) == 6  # the three, two stateless, the one told the parameters
    for name in files:
        tensors, meta = _tensors_and_metadata(env_dir / "models" / name)
        tensors_data, meta_data = _tensors_and_metadata(data_dir / "models" / name)
        assert meta == meta_data, name
        assert tensors.keys() == tensors_data.keys()
        for key in tensors:
            np.testing.assert_array_equal(tensors[key], tensors_data[key], err_msg=name)
    pd.testing.assert_frame_equal(
        pd.read_csv(env_dir / "results_per_seed.csv"),
        pd.read_csv(data_dir / "results_per_seed.csv"),
    )


def test_data_run_says_how_it_split_and_what_it_skipped(runs):
    result = runs["data"]
    assert result.stages["collect"] == "read"
    report = (result.out_dir / "report.md").read_text()
    assert report.startswith(f"# Hidden-parameter analysis: {runs['file']} (recorded on {ENV})")
    assert "split where the file says (hp-analyze collect): the first 128 train" in report
    assert "Not counted: the count compares two episodes" in report
    assert "Not drawn: the run reads recorded data" in report
    assert not (result.out_dir / "count.csv").exists()
    assert (result.out_dir / "state_effects.csv").is_file()
    assert (result.out_dir / "disentanglement.csv").is_file()
    meta = json.loads((result.out_dir / "config.json").read_text())
    assert meta["config"]["data"] == str(runs["file"])
    assert meta["data"]["train"] == [0, 128] and meta["data"]["held_out"] == [128, runs["n"]]


def test_explain_on_a_data_run_reads_the_file(runs):
    result = explain_run(runs["data"].out_dir, progress_bar=False)
    assert len(result.state_effects)
    with pytest.raises(ValueError, match="need a simulator, and this run reads recorded data"):
        explain_run(runs["data"].out_dir, progress_bar=False, null=True)


def test_unlabelled_data_fits_the_models_and_scores_nothing(runs, tmp_path):
    data = TrajectoryDataset.load(runs["file"])
    logs = {"source": "a robot's logs"}  # and no hidden_params, no prior
    unlabelled = TrajectoryDataset(
        data.observations, data.actions, None, data.lengths, metadata=logs
    )
    file = tmp_path / "logs.safetensors"
    unlabelled.save(file)
    config = datasets.data_config(file, quick=True)
    assert config.env_id == "logs.safetensors" and config.horizon == data.horizon
    result = run_pipeline(config, tmp_path / "run", progress_bar=False)
    assert result.results.empty
    report = (result.out_dir / "report.md").read_text()
    assert report.startswith(f"# Hidden-parameter analysis: {file}\n")
    assert "carry no hidden-parameter labels" in report
    # a fifth held out (no evaluation sets to make room for)
    assert f"trajectories {len(data) - len(data) // 5} to {len(data) - 1} are held out" in report


def test_data_split_errors_name_the_numbers(runs, tmp_path):
    with pytest.raises(ValueError, match="holds 128 training trajectories"):
        datasets.training_data(datasets.data_config(runs["file"], overrides={"n_train": 200}))
    config = datasets.data_config(runs["file"], quick=True, overrides={"n_eval_seeds": 5})
    with pytest.raises(ValueError, match="5 sets of n_labelled \\+ n_test = 30"):
        datasets.evaluation_sets(config)
    with pytest.raises(ValueError, match="is not a file"):
        datasets.data_config(tmp_path / "missing.safetensors")
    with pytest.raises(TypeError, match=r"PipelineConfig\.data must be a file path"):
        PipelineConfig(env_id=ENV, data="")


def test_concatenate_keeps_order_and_refuses_other_parts(hp_data):
    both = TrajectoryDataset.concatenate([hp_data[:3], hp_data[3:5]], metadata={"a": 1})
    np.testing.assert_array_equal(both.observations, hp_data.observations[:5])
    pd.testing.assert_frame_equal(both.hidden_params, hp_data.hidden_params[:5])
    assert both.metadata == {"a": 1}
    assert TrajectoryDataset.concatenate([hp_data[:2]]).metadata == hp_data.metadata
    cut = TrajectoryDataset(hp_data.observations[:2, :5], hp_data.actions[:2, :4])
    with pytest.raises(ValueError, match="parts\\[1\\] has horizon 4"):
        TrajectoryDataset.concatenate([hp_data[:2], cut])
    with pytest.raises(ValueError, match="at least one"):
        TrajectoryDataset.concatenate([])


def test_cli_collect_then_run_data(tmp_path, capsys):
    file = tmp_path / "mc.safetensors"
    assert main(["collect", "--env", ENV, "--quick", "--out", str(file), "--no-progress"]) == 0
    assert "188 trajectories (128 for training" in capsys.readouterr().out
    out = tmp_path / "run"
    assert main(["run", "--data", str(file), "--quick", "--out", str(out), "--no-progress"]) == 0
    assert (out / "report.md").is_file()
    with pytest.raises(SystemExit):
        main(["run", "--data", str(file), "--hidden", "m=uniform(1, 2)", "--out", str(out)])
    assert "--hidden, --env-kwargs and --policy go with --env" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["run", "--data", str(file), "--env", ENV, "--out", str(out)])
    assert "not allowed with argument" in capsys.readouterr().err


# ---------------------------------------------------------------------------- --policy
@pytest.fixture(scope="module")
def ppo_file(tmp_path_factory):
    from stable_baselines3 import PPO

    path = tmp_path_factory.mktemp("policy") / "ppo.zip"
    PPO("MlpPolicy", ENV, n_steps=64, batch_size=32, seed=0, device="cpu").learn(64).save(path)
    return path


def test_policy_file_loads_without_unpickling_and_acts_like_sb3s_load(ppo_file):
    from stable_baselines3 import PPO

    env = gym.make(ENV)
    model = load_policy_file(ppo_file, env.observation_space, env.action_space)
    obs = np.random.default_rng(0).normal(size=(6, 2)).astype(np.float32)
    expected = PPO.load(ppo_file, device="cpu").predict(obs, deterministic=True)[0]
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], expected)
    policy, state = FilePolicy(model, "ppo"), torch.random.get_rng_state()
    first = policy(obs, np.random.default_rng(1))
    np.testing.assert_array_equal(first, policy(obs, np.random.default_rng(1)))
    assert torch.equal(state, torch.random.get_rng_state())  # torch's global stream untouched


def test_policy_file_refusals_name_the_cause(ppo_file, tmp_path):
    from stable_baselines3 import PPO

    env = gym.make(ENV)
    custom = tmp_path / "custom.zip"
    PPO("MlpPolicy", ENV, n_steps=64, policy_kwargs={"activation_fn": torch.nn.ReLU}).save(custom)
    with pytest.raises(ValueError, match="keeps its policy_kwargs pickled"):
        load_policy_file(custom, env.observation_space, env.action_space)
    with pytest.raises(ValueError, match="does not hold a PPO policy for observations"):
        load_policy_file(ppo_file, gym.spaces.Box(-1, 1, (5,)), env.action_space)
    with pytest.raises(ValueError, match="is not an SB3 model file"):
        load_policy_file(tmp_path / "none.zip", env.observation_space, env.action_space)
    with pytest.raises(ValueError, match="algorithm must be one of"):
        load_policy_file(ppo_file, env.observation_space, env.action_space, algorithm="PPG")
    with pytest.raises(ValueError, match=r"PipelineConfig\.policy must be 'random', 'sticky' or"):
        PipelineConfig(env_id=ENV, policy="ppo.pt")


def test_run_collects_with_the_policy_file(ppo_file, tmp_path):
    config = default_config(ENV, quick=True, overrides={"policy": str(ppo_file)})
    first = datasets.collect(config, "train", 16)
    np.testing.assert_array_equal(first.actions, datasets.collect(config, "train", 16).actions)
    assert first.metadata["policy"] == f"PPO policy file {ppo_file}"
    out = tmp_path / "run"
    argv = ["run", "--env", ENV, "--policy", str(ppo_file), "--quick", "--out", str(out)]
    assert main([*argv, "--no-progress"]) == 0
    meta = json.loads((out / "config.json").read_text())
    assert meta["config"]["policy"] == str(ppo_file)
    assert meta["config"]["policy_algorithm"] == "PPO"


def test_a_dataset_from_an_sb3_buffer_goes_through_the_same_way(tmp_path):
    from stable_baselines3 import DQN

    dqn = DQN("MlpPolicy", ENV, learning_starts=100, buffer_size=5000, seed=0, device="cpu")
    file = tmp_path / "buffer.safetensors"
    TrajectoryDataset.from_buffer(dqn.learn(2000), horizon=20, min_length=20).save(file)
    config = datasets.data_config(file, quick=True, overrides={"n_train": 64})
    result = run_pipeline(config, tmp_path / "run", progress_bar=False)
    assert result.stages["collect"] == "read" and result.results.empty
    assert (result.out_dir / "state_effects.csv").is_file()
    assert "carry no hidden-parameter labels" in (result.out_dir / "report.md").read_text()


def test_compare_runs_script_finds_the_runs_identical_and_a_change(runs, tmp_path, capsys):
    import shutil

    from env_helpers import load_script

    script = load_script("scripts/compare_runs.py")
    env_dir, data_dir = runs["env"], runs["data"].out_dir
    assert script.main([str(env_dir), str(data_dir)]) == 0
    assert "tensors and the metadata identical" in capsys.readouterr().out
    other = tmp_path / "other"
    shutil.copytree(data_dir, other)
    (other / "models" / "embedder.safetensors").unlink()
    table = script.compare_runs(env_dir, other)
    assert table.set_index("file").loc["models/embedder.safetensors", "detail"] == "missing"
    assert script.main([str(env_dir), str(other)]) == 1
