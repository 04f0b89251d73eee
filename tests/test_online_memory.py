"""The O(1) online memory: ``initial_memory`` / ``memory_step`` / ``memory_step_tensor`` equal
``memory(data)`` along real trajectories, and their bad inputs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch as th

from sb3_hiddenparam import (
    LatentBisimEmbedder,
    TimeInvariantWorldModel,
    TrajectoryDataset,
    collect_trajectories,
)
from sb3_hiddenparam.common import NotFittedError

ROOT = Path(__file__).resolve().parents[1]
PAPER_MODELS = ROOT / "runs" / "mountain_car" / "models"
#: float32 tolerance of the step-by-step memory against the whole-sequence GRU
TOLERANCE = 1e-5
#: (env id, trajectories, transitions): Discrete actions, then two Box-action envs; the
#: episodes of HP-MountainCar-v0 and HP-UAV-v0 end at different steps (variable lengths)
ENVS = {
    "HP-MountainCar-v0": (24, 200),
    "HP-UAV-v0": (12, 400),
    "HP-Pusher-v0": (8, 100),
}
#: world-model variants: both memory inputs, a split memory, the baseline
VARIANTS = {
    "transition": {},
    "state_action": {"memory_input": "state_action"},
    "split": {"invariant_size": 3},
    "baseline": {"time_invariant": False},
}


@pytest.fixture(scope="module")
def env_data() -> dict[str, TrajectoryDataset]:
    return {
        env_id: collect_trajectories(env_id, n, horizon, seed=3, progress_bar=False)
        for env_id, (n, horizon) in ENVS.items()
    }


@pytest.fixture(scope="module")
def fitted(env_data, wm_kwargs) -> dict[tuple[str, str], TimeInvariantWorldModel]:
    models = {}
    for env_id, data in env_data.items():
        for variant, changes in VARIANTS.items():
            kwargs = {**wm_kwargs, "n_epochs": 1, **changes}
            model = TimeInvariantWorldModel(data.observation_space, data.action_space, **kwargs)
            models[env_id, variant] = model.fit(data)
    return models


def stepped_memory(model: TimeInvariantWorldModel, data: TrajectoryDataset) -> np.ndarray:
    """``memory(data)`` rebuilt with ``memory_step``: each trajectory stepped while it lasts,
    its memory held after its last transition (as ``memory`` does past a length)."""
    memory = model.initial_memory(len(data))
    out = [memory]
    for t in range(data.horizon):
        new = model.memory_step(
            memory, data.observations[:, t], data.actions[:, t], data.observations[:, t + 1]
        )
        memory = np.where((t < data.lengths)[:, None], new, memory)
        out.append(memory)
    return np.stack(out, axis=1)


@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("env_id", list(ENVS))
def test_memory_step_equals_memory(env_data, fitted, env_id, variant):
    data, model = env_data[env_id], fitted[env_id, variant]
    expected = model.memory(data)
    stepped = stepped_memory(model, data)
    assert stepped.dtype == np.float32 and stepped.shape == expected.shape
    difference = float(np.abs(stepped - expected).max())
    print(f"{env_id} {variant}: max abs difference {difference:.2e}")
    assert difference <= TOLERANCE
    assert np.abs(expected[:, -1]).max() > 0.05  # a memory that moved: the check means something
    if env_id != "HP-Pusher-v0":  # the other two have episodes that end early
        assert data.lengths.min() < data.horizon


@pytest.mark.skipif(
    not (PAPER_MODELS / "time_invariant_world_model.safetensors").is_file(),
    reason="no paper-scale models in runs/mountain_car/models (make demo writes them)",
)
def test_memory_step_equals_memory_paper_scale():
    data = collect_trajectories("HP-MountainCar-v0", 64, 200, seed=5, progress_bar=False)
    for name in ("baseline_world_model", "time_invariant_world_model"):
        model = TimeInvariantWorldModel.load(PAPER_MODELS / f"{name}.safetensors", device="cpu")
        difference = float(np.abs(stepped_memory(model, data) - model.memory(data)).max())
        print(f"paper-scale {name}: max abs difference {difference:.2e}")
        assert difference <= TOLERANCE


def test_memory_step_feeds_the_embedder(hp_data, ti_model, embedder):
    stepped = stepped_memory(ti_model, hp_data)
    np.testing.assert_allclose(
        embedder.transform(stepped), embedder.transform(ti_model.memory(hp_data)), atol=1e-4
    )
    assert isinstance(embedder, LatentBisimEmbedder)


@pytest.mark.parametrize("env_id", ["HP-MountainCar-v0", "HP-UAV-v0"])
def test_memory_step_tensor_equals_memory_step(env_data, fitted, env_id):
    data, model = env_data[env_id], fitted[env_id, "transition"]
    memory = model.initial_memory(len(data))
    memory_t = th.as_tensor(memory)
    for t in range(20):
        args = (data.observations[:, t], data.actions[:, t], data.observations[:, t + 1])
        memory = model.memory_step(memory, *args)
        memory_t = model.memory_step_tensor(memory_t, *(th.as_tensor(a) for a in args))
        assert isinstance(memory_t, th.Tensor) and memory_t.dtype == th.float32
        assert not memory_t.requires_grad and not memory_t.is_inference()
        np.testing.assert_array_equal(memory_t.numpy(), memory)


def test_initial_memory(ti_model):
    memory = ti_model.initial_memory(3)
    assert memory.dtype == np.float32 and memory.shape == (3, ti_model.hidden_size)
    assert not memory.any()
    for bad in (0, -1):
        with pytest.raises(ValueError, match="n must be an integer >= 1"):
            ti_model.initial_memory(bad)
    with pytest.raises(TypeError, match="n must be an integer"):
        ti_model.initial_memory(2.0)


def test_memory_step_any_leading_shape_and_no_input_changed(hp_data, ti_model):
    obs, act, nxt = hp_data.observations[:6, 0], hp_data.actions[:6, 0], hp_data.observations[:6, 1]
    memory = np.random.default_rng(0).normal(size=(6, ti_model.hidden_size)).astype(np.float32)
    before = [a.copy() for a in (memory, obs, act, nxt)]
    flat = ti_model.memory_step(memory, obs, act, nxt)
    for array, copy in zip((memory, obs, act, nxt), before, strict=True):
        np.testing.assert_array_equal(array, copy)
    assert not np.shares_memory(flat, memory)
    grid = ti_model.memory_step(
        memory.reshape(2, 3, -1), obs.reshape(2, 3, -1), act.reshape(2, 3), nxt.reshape(2, 3, -1)
    )
    np.testing.assert_array_equal(grid.reshape(6, -1), flat)
    single = ti_model.memory_step(memory[0], obs[0], act[0], nxt[0])
    np.testing.assert_allclose(single, flat[0], atol=1e-6)
    # float64 inputs (what many envs return) give the float32 result of the float32 data
    np.testing.assert_array_equal(
        ti_model.memory_step(memory, obs.astype(np.float64), act, nxt.astype(np.float64)), flat
    )


def test_memory_step_state_action_needs_no_next_observations(env_data, fitted):
    data = env_data["HP-MountainCar-v0"]
    model = fitted["HP-MountainCar-v0", "state_action"]
    args = (model.initial_memory(len(data)), data.observations[:, 0], data.actions[:, 0])
    np.testing.assert_array_equal(
        model.memory_step(*args, None), model.memory_step(*args, data.observations[:, 1])
    )
    tensors = [th.as_tensor(a) for a in args]
    np.testing.assert_array_equal(
        model.memory_step_tensor(*tensors, None).numpy(), model.memory_step(*args, None)
    )


# ---------------------------------------------------------------------- bad input
def _inputs(model: TimeInvariantWorldModel, n: int = 4) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(n, model.obs_dim)).astype(np.float32)
    return {
        "memory": np.zeros((n, model.hidden_size), np.float32),
        "observations": obs,
        "actions": rng.integers(0, 3, size=n),
        "next_observations": obs + 0.01,
    }


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("memory", np.zeros((4, 5), np.float32), r"memory must have shape \(\.\.\., 8\)"),
        ("memory", np.zeros((3, 8), np.float32), r"memory must have shape \(4, 8\).*got \(3, 8\)"),
        ("observations", np.zeros((4, 3)), r"observations must have shape \(\.\.\., 2\)"),
        ("actions", np.zeros((4, 1), int), r"actions must have shape \(4,\) \(Discrete\)"),
        ("actions", np.array([0, 1, 2, 3]), r"actions must lie in \[0, 3\)"),
        ("actions", np.array([0, 1, 0.5, 1]), "actions must be whole numbers"),
        ("next_observations", np.zeros((4, 3)), r"next_observations must have shape \(\.\.\., 2\)"),
        (
            "next_observations",
            np.zeros((5, 2)),
            r"next_observations must have shape \(4, 2\) to match observations, got \(5, 2\)",
        ),
        ("next_observations", None, "next_observations must be given for memory_input="),
        ("observations", np.array([[0.0, np.nan]] * 4), "observations must be finite"),
        ("memory", np.full((4, 8), np.inf, np.float32), "memory must be finite"),
    ],
)
def test_memory_step_bad_input(ti_model, field, value, message):
    inputs = {**_inputs(ti_model), field: value}
    with pytest.raises(ValueError, match=message):
        ti_model.memory_step(**inputs)


def test_memory_step_box_actions_bad_shape(env_data, fitted):
    model = fitted["HP-Pusher-v0", "transition"]
    obs = env_data["HP-Pusher-v0"].observations[:4, 0]
    with pytest.raises(ValueError, match=r"actions must have shape \(\.\.\., 2\), got shape"):
        model.memory_step(model.initial_memory(4), obs, np.zeros((4, 3)), obs)
    with pytest.raises(ValueError, match=r"actions must have shape \(4, 2\), got \(3, 2\)"):
        model.memory_step(model.initial_memory(4), obs, np.zeros((3, 2)), obs)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("memory", th.zeros(4, 5), r"memory must have shape \(4, 8\), got \(4, 5\)"),
        ("actions", th.zeros(4, 1), r"actions must have shape \(4,\), got \(4, 1\)"),
        ("next_observations", th.zeros(3, 2), r"next_observations must have shape \(4, 2\)"),
        ("observations", th.zeros(4), r"observations must have shape \(n, 2\), got \(4,\)"),
        ("next_observations", None, "next_observations must be given"),
    ],
)
def test_memory_step_tensor_bad_input(ti_model, field, value, message):
    inputs = {name: th.as_tensor(array) for name, array in _inputs(ti_model).items()}
    inputs[field] = value
    with pytest.raises(ValueError, match=message):
        ti_model.memory_step_tensor(**inputs)


def test_memory_step_tensor_refuses_arrays(ti_model):
    inputs = {name: th.as_tensor(array) for name, array in _inputs(ti_model).items()}
    inputs["observations"] = inputs["observations"].numpy()
    with pytest.raises(TypeError, match=r"observations must be a torch\.Tensor, got ndarray"):
        ti_model.memory_step_tensor(**inputs)


def test_online_memory_needs_a_fitted_model(hp_data, wm_kwargs):
    model = TimeInvariantWorldModel(hp_data.observation_space, hp_data.action_space, **wm_kwargs)
    inputs = _inputs(model)
    for call in (
        lambda: model.initial_memory(2),
        lambda: model.memory_step(**inputs),
        lambda: model.memory_step_tensor(**{k: th.as_tensor(v) for k, v in inputs.items()}),
    ):
        with pytest.raises(NotFittedError, match="not fitted yet"):
            call()


def test_normalisation_cache_follows_refits_and_loads(hp_data, wm_kwargs, tmp_path):
    model = TimeInvariantWorldModel(hp_data.observation_space, hp_data.action_space, **wm_kwargs)
    model.fit(hp_data)
    inputs = _inputs(model)
    model.memory_step(**inputs)  # builds the cache
    other = hp_data.split(0.5, seed=1)[0]
    model.fit(other)  # new statistics: the cache must not keep the old ones
    fresh = TimeInvariantWorldModel(hp_data.observation_space, hp_data.action_space, **wm_kwargs)
    fresh.fit(other)
    np.testing.assert_array_equal(model.memory_step(**inputs), fresh.memory_step(**inputs))
    model.save(tmp_path / "model.safetensors")
    loaded = TimeInvariantWorldModel.load(tmp_path / "model.safetensors", device="cpu")
    np.testing.assert_array_equal(loaded.memory_step(**inputs), model.memory_step(**inputs))


# ---------------------------------------------------------------------- past the horizon
@pytest.fixture(scope="module")
def short_model(wm_kwargs) -> TimeInvariantWorldModel:
    """A tiny model fitted on pieces of 20 transitions of HP-MountainCar-v0."""
    data = collect_trajectories("HP-MountainCar-v0", 32, 20, seed=4, progress_bar=False)
    model = TimeInvariantWorldModel(data.observation_space, data.action_space, **wm_kwargs)
    return model.fit(data)


def held_memory(model, data, **hold) -> np.ndarray:
    """Memories stepped online with ``steps`` (each trajectory's step count) and ``hold``."""
    memory = model.initial_memory(len(data))
    out = [memory]
    for t in range(data.horizon):
        memory = model.memory_step(
            memory,
            data.observations[:, t],
            data.actions[:, t],
            data.observations[:, t + 1],
            steps=np.minimum(t, data.lengths),  # a finished trajectory: held past its length
            **hold,
        )
        memory = np.where((t < data.lengths)[:, None], memory, out[-1])
        out.append(memory)
    return np.stack(out, axis=1)


def test_train_horizon_is_the_longest_training_trajectory(short_model, fitted):
    assert short_model.train_horizon_ == 20
    assert fitted["HP-MountainCar-v0", "transition"].train_horizon_ <= 200


@pytest.mark.parametrize("hold", [{}, {"hold_after": 7}, {"hold_after": None}])
def test_memory_step_holds_after_the_training_horizon(env_data, short_model, hold):
    data = env_data["HP-MountainCar-v0"]  # 200 transitions, some episodes shorter
    limit = hold.get("hold_after", short_model.train_horizon_)
    full = short_model.memory(data)
    index = np.arange(data.horizon + 1) if limit is None else np.minimum(np.arange(201), limit)
    stepped = held_memory(short_model, data, **hold)
    assert float(np.abs(stepped - full[:, index]).max()) <= TOLERANCE
    if limit is not None:  # held: the memory at the end is the one after `limit` steps
        np.testing.assert_array_equal(stepped[:, -1], stepped[:, limit])
        assert np.abs(full[:, -1] - full[:, limit]).max() > 1e-3  # running would differ


def test_memory_step_holds_per_row(short_model, hp_data):
    inputs = _inputs(short_model, n=3)
    inputs["memory"] = np.random.default_rng(1).normal(size=(3, 8)).astype(np.float32)
    free = short_model.memory_step(**inputs)
    out = short_model.memory_step(**inputs, steps=np.array([0, 19, 20]))
    np.testing.assert_array_equal(out[:2], free[:2])
    np.testing.assert_array_equal(out[2], inputs["memory"][2])
    all_held = short_model.memory_step(**inputs, steps=25)  # one count for every row
    np.testing.assert_array_equal(all_held, inputs["memory"])
    tensors = {k: th.as_tensor(v) for k, v in inputs.items()}
    out_t = short_model.memory_step_tensor(**tensors, steps=th.tensor([0, 19, 20]))
    np.testing.assert_array_equal(out_t.numpy(), out)
    out_t = short_model.memory_step_tensor(**tensors, steps=th.tensor([0, 19, 20]), hold_after=None)
    np.testing.assert_array_equal(out_t.numpy(), free)


@pytest.mark.parametrize(
    ("changes", "error", "message"),
    [
        (
            {"steps": np.array([0, 1])},
            ValueError,
            r"steps must have shape \(4,\) .*got shape \(2,\)",
        ),
        ({"steps": np.zeros(4)}, ValueError, "steps must hold integers, got dtype float64"),
        ({"steps": np.array([0, 1, -1, 2])}, ValueError, "steps must be >= 0, got -1"),
        ({"steps": 0, "hold_after": "horizon"}, ValueError, "hold_after must be 'train_horizon'"),
        ({"steps": 0, "hold_after": -2}, ValueError, "hold_after must be an integer >= 0"),
        ({"steps": 0, "hold_after": 2.5}, TypeError, "hold_after must be an integer"),
    ],
)
def test_memory_step_bad_steps(short_model, changes, error, message):
    with pytest.raises(error, match=message):
        short_model.memory_step(**_inputs(short_model), **changes)


def test_memory_step_tensor_bad_steps(short_model):
    tensors = {k: th.as_tensor(v) for k, v in _inputs(short_model).items()}
    with pytest.raises(ValueError, match=r"steps must have shape \(4,\), got \(4, 1\)"):
        short_model.memory_step_tensor(**tensors, steps=th.zeros(4, 1, dtype=th.long))
    with pytest.raises(ValueError, match=r"steps must be an integer tensor, got torch\.float32"):
        short_model.memory_step_tensor(**tensors, steps=th.zeros(4))
    with pytest.raises(TypeError, match=r"steps must be a torch\.Tensor, got ndarray"):
        short_model.memory_step_tensor(**tensors, steps=np.zeros(4, int))


def _rewrite_metadata(path: Path, **changes) -> None:
    """Make ``path`` look like an older archive: metadata entries removed (None) or changed."""
    from sb3_hiddenparam.io import load_archive, save_archive

    arrays, metadata = load_archive(path, "TimeInvariantWorldModel")
    for key, value in changes.items():
        if value is None:
            metadata.pop(key, None)
        else:
            metadata[key] = value
    save_archive(path, "TimeInvariantWorldModel", arrays, metadata)


def test_train_horizon_saved_and_read_from_older_archives(short_model, tmp_path):
    path = tmp_path / "model.safetensors"
    short_model.save(path)
    assert TimeInvariantWorldModel.load(path, "cpu").train_horizon_ == 20
    # 0.1 archives have no train_horizon: the data's collection horizon stands in
    _rewrite_metadata(path, train_horizon=None)
    assert TimeInvariantWorldModel.load(path, "cpu").train_horizon_ == 20
    # ... and without data metadata there is none: holding needs an explicit number
    _rewrite_metadata(path, data_metadata=None)
    old = TimeInvariantWorldModel.load(path, "cpu")
    assert old.train_horizon_ is None
    inputs = _inputs(old)
    with pytest.raises(ValueError, match="records no training horizon"):
        old.memory_step(**inputs, steps=30)
    np.testing.assert_array_equal(
        old.memory_step(**inputs, steps=30, hold_after=None), old.memory_step(**inputs)
    )
    np.testing.assert_array_equal(old.memory_step(**inputs, steps=30, hold_after=20), 0)
    _rewrite_metadata(path, train_horizon=0)
    with pytest.raises(ValueError, match="train_horizon must be an integer >= 1"):
        TimeInvariantWorldModel.load(path, "cpu")


def test_past_horizon_experiment_quick(tmp_path, capsys):
    import runpy

    module = runpy.run_path(str(ROOT / "experiments" / "past_horizon.py"))
    results = module["main"](["--quick", "--out", str(tmp_path / "past.csv")])
    printed = capsys.readouterr().out
    assert "| probe" in printed and "step 30" in printed
    assert set(results["memory"]) == {"running", "held"}
    assert set(results["features"]) == {
        "Time-Invariant",
        "Time-Invariant + Embedding",
        "Baseline",
    }
    assert (tmp_path / "past.csv").is_file() and (tmp_path / "past_summary.csv").is_file()
    # held: every later step scores what the training horizon (10) scores
    held = results[(results["memory"] == "held") & (results["probe"] == "same step")]
    per_step = held.pivot_table(index=["seed", "features"], columns="step", values="value")
    np.testing.assert_array_equal(per_step[30], per_step[10])


def test_online_memory_benchmark_quick(tmp_path, capsys):
    import runpy

    module = runpy.run_path(str(ROOT / "benchmarks" / "bench_online_memory.py"))
    assert module["main"](["--quick", "--out", str(tmp_path / "bench.md")]) == 0
    printed = capsys.readouterr().out
    for way in ("memory_step", "memory_step_tensor", "memory(data) over history"):
        assert f"| {way} " in printed
    assert "max abs difference" in printed and (tmp_path / "bench.md").is_file()


def test_resolve_hold_after(short_model):
    assert short_model.resolve_hold_after() == short_model.train_horizon_ == 20
    assert short_model.resolve_hold_after(35) == 35
    assert short_model.resolve_hold_after(None) is None
    with pytest.raises(ValueError, match="hold_after must be 'train_horizon'"):
        short_model.resolve_hold_after("50")
