"""HiddenParamVecEnv: online features equal the recorded-trajectory ones, per-sub-env episode
starts, terminal observations, SB3's VecEnvs, VecNormalize, evaluation, replay buffers, save and
load, bad input, and the example's --quick run."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from conftest import TINY_EMBEDDER, TINY_WORLD_MODEL
from env_helpers import run_script
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

from sb3_hiddenparam import (
    LatentBisimEmbedder,
    TimeInvariantWorldModel,
    TrajectoryDataset,
    collect_trajectories,
)
from sb3_hiddenparam.io import load_archive
from sb3_hiddenparam.sb3 import (
    FEATURES_KEY,
    OBSERVATION_KEY,
    FeaturesLayout,
    HiddenParamFeaturesExtractor,
    HiddenParamVecEnv,
)

ROOT = Path(__file__).resolve().parents[1]
ENV_ID = "HP-MountainCar-v0"
#: episode lengths of the two sub-envs of the hand-stepped tests (they end at different steps)
EPISODE_STEPS = (5, 8)
N_STEPS = 13
ATOL = 1e-5


def _make(env_id: str, max_episode_steps: int, seed: int):
    def make() -> gym.Env:
        env = gym.make(env_id, max_episode_steps=max_episode_steps)
        env.reset(seed=seed)
        return env

    return make


def _venv(cls=DummyVecEnv, env_id: str = ENV_ID, steps=EPISODE_STEPS, **kwargs):
    venv = cls([_make(env_id, n, seed) for seed, n in enumerate(steps)], **kwargs)
    venv.seed(0)
    return venv


def _actions(n_steps: int = N_STEPS, n_envs: int = len(EPISODE_STEPS)) -> np.ndarray:
    return np.random.default_rng(1).integers(0, 3, size=(n_steps, n_envs))


def _run(venv: HiddenParamVecEnv, actions: np.ndarray):
    """Step ``venv`` with ``actions``; return per-step (env obs, features, dones, infos)."""
    layout = venv.features_layout
    obs, feats = layout.split(venv.reset())
    steps = [(obs, feats, np.zeros(venv.num_envs, bool), [{}] * venv.num_envs)]
    for action in actions:
        out, _, dones, infos = venv.step(action)
        obs, feats = layout.split(out)
        steps.append((obs, feats, dones, infos))
    return steps


def _episodes(steps, actions, env: int):
    """The episodes of sub-env ``env`` in a ``_run``: (observations, actions, features at each
    step with the terminal features last, whether it ended)."""
    episodes = []
    obs, acts, feats = [steps[0][0][env]], [], [steps[0][1][env]]
    for t, (o, f, dones, infos) in enumerate(steps[1:]):
        acts.append(actions[t][env])
        if dones[env]:
            layout_terminal = infos[env]["terminal_observation"]
            obs.append(layout_terminal["observation"])
            feats.append(layout_terminal["hidden_params"])
            episodes.append((np.array(obs), np.array(acts), np.array(feats), True))
            obs, acts, feats = [o[env]], [], [f[env]]
        else:
            obs.append(o[env])
            feats.append(f[env])
    if acts:
        episodes.append((np.array(obs), np.array(acts), np.array(feats), False))
    return episodes


def _expected(model, embedder, observations, actions, features: str) -> np.ndarray:
    """Features of the recorded trajectory: ``transform(memory(dataset))`` of the same steps."""
    data = TrajectoryDataset(
        observations[None],
        actions[None],
        observation_space=model.observation_space,
        action_space=model.action_space,
    )
    memory = model.memory(data)[0]
    if features == "embedding":
        return embedder.transform(memory)
    if features == "time_invariant_memory":
        return memory[:, : model.invariant_size]
    return memory


# ---------------------------------------------------------------------------- features
@pytest.mark.parametrize("features", ["embedding", "time_invariant_memory", "memory"])
def test_features_equal_the_recorded_trajectory_memory(ti_model, embedder, features):
    venv = HiddenParamVecEnv(
        _venv(), ti_model, embedder if features == "embedding" else None, features=features
    )
    actions = _actions()
    steps = _run(venv, actions)
    for env, length in enumerate(EPISODE_STEPS):
        episodes = _episodes(steps, actions, env)
        assert len(episodes[0][1]) == length and episodes[0][3]  # the first one ended
        for observations, acts, feats, _ in episodes:
            expected = _expected(ti_model, embedder, observations, acts, features)
            np.testing.assert_allclose(feats, expected, atol=ATOL, rtol=0)


def test_episode_start_zeroes_that_sub_env_only(ti_model, embedder):
    venv = HiddenParamVecEnv(_venv(), ti_model, embedder)
    actions = _actions()
    steps = _run(venv, actions)
    initial = embedder.transform(ti_model.initial_memory(1))[0]
    first_end = EPISODE_STEPS[0]  # sub-env 0 ends here, sub-env 1 runs on
    _, feats, dones, _ = steps[first_end]
    assert dones.tolist() == [True, False]
    np.testing.assert_allclose(feats[0], initial, atol=ATOL)
    assert np.abs(feats[1] - initial).max() > 1e-3
    # the wrapper's own state: sub-env 0 starts over, sub-env 1 keeps counting
    venv.reset()
    for action in actions[:first_end]:
        venv.step(action)
    assert venv.episode_steps.tolist() == [0, first_end]
    np.testing.assert_array_equal(venv.memory[0], ti_model.initial_memory(1)[0])
    assert np.abs(venv.memory[1]).max() > 0


def test_terminal_observation_gets_the_final_features(ti_model, embedder):
    venv = HiddenParamVecEnv(_venv(), ti_model, embedder, observation_layout="flat")
    actions = _actions()
    venv.reset()
    for t in range(EPISODE_STEPS[0]):
        out, _, dones, infos = venv.step(actions[t])
    terminal = infos[0]["terminal_observation"]
    assert terminal.shape == (2 + embedder.embedding_dim,) and terminal.dtype == np.float32
    assert dones[0] and not dones[1]
    # the terminal features are those after the last transition, not the new episode's
    assert not np.allclose(terminal[2:], out[0, 2:])
    initial = embedder.transform(ti_model.initial_memory(1))[0]
    np.testing.assert_allclose(out[0, 2:], initial, atol=ATOL)


def test_subproc_vec_env_gives_the_same_features(ti_model, embedder):
    actions = _actions()
    expected = _run(HiddenParamVecEnv(_venv(), ti_model, embedder), actions)
    subproc = _venv(SubprocVecEnv, start_method="fork")
    try:
        got = _run(HiddenParamVecEnv(subproc, ti_model, embedder), actions)
    finally:
        subproc.close()
    for (obs_a, feats_a, dones_a, infos_a), (obs_b, feats_b, dones_b, infos_b) in zip(
        expected, got, strict=True
    ):
        np.testing.assert_array_equal(obs_a, obs_b)
        np.testing.assert_allclose(feats_a, feats_b, atol=1e-6)
        np.testing.assert_array_equal(dones_a, dones_b)
        for info_a, info_b in zip(infos_a, infos_b, strict=True):
            if "terminal_observation" in info_a:
                np.testing.assert_allclose(
                    info_a["terminal_observation"][FEATURES_KEY],
                    info_b["terminal_observation"][FEATURES_KEY],
                    atol=1e-6,
                )


@pytest.mark.parametrize("hold_after", [3, "train_horizon", None])
def test_memory_is_held_past_the_horizon(ti_model, embedder, hold_after):
    limit = {3: 3, "train_horizon": ti_model.train_horizon_, None: None}[hold_after]
    assert ti_model.train_horizon_ == 8  # the fixture's trajectories
    venv = HiddenParamVecEnv(_venv(steps=(12, 12)), ti_model, embedder, hold_after=hold_after)
    assert venv.hold_limit == limit
    actions = _actions(11)
    steps = _run(venv, actions)
    observations, acts, feats, _ = _episodes(steps, actions, 0)[0]
    expected = _expected(ti_model, embedder, observations, acts, "embedding")
    if limit is None:  # running: the recorded-trajectory memory all along
        np.testing.assert_allclose(feats, expected, atol=ATOL)
        return
    np.testing.assert_allclose(feats[: limit + 1], expected[: limit + 1], atol=ATOL)
    for t in range(limit + 1, len(feats)):  # held at the memory after `limit` transitions
        np.testing.assert_allclose(feats[t], expected[limit], atol=ATOL)
    assert np.abs(expected[-1] - expected[limit]).max() > 1e-4  # holding made a difference


def test_held_and_running_sub_envs_in_one_step(ti_model, embedder):
    """Sub-envs on different steps of their episodes: in one vector step some memories are
    held (only the others go through the GRU) and some start again; each sub-env's features
    are still those of its own recorded episodes, held after 3 transitions."""
    venv = HiddenParamVecEnv(_venv(steps=(5, 8, 3)), ti_model, embedder, hold_after=3)
    actions = _actions(n_envs=3)
    steps = _run(venv, actions)
    n_checked = 0
    for env in range(3):
        for observations, acts, feats, _ in _episodes(steps, actions, env):
            expected = _expected(ti_model, embedder, observations, acts, "embedding")
            held = np.array([expected[min(t, 3)] for t in range(len(feats))])
            np.testing.assert_allclose(feats, held, atol=ATOL)
            n_checked += len(feats)
    assert n_checked >= 13 * 3


def test_layouts(ti_model, embedder):
    dict_env = HiddenParamVecEnv(_venv(), ti_model, embedder)
    flat_env = HiddenParamVecEnv(_venv(), ti_model, embedder, observation_layout="flat")
    d = embedder.embedding_dim
    assert set(dict_env.observation_space.spaces) == {OBSERVATION_KEY, FEATURES_KEY}
    assert dict_env.observation_space[OBSERVATION_KEY] == ti_model.observation_space
    assert dict_env.observation_space[FEATURES_KEY].shape == (d,)
    assert flat_env.observation_space.shape == (2 + d,)
    assert dict_env.features_layout == FeaturesLayout("dict", 2, d)
    assert flat_env.features_layout.to_dict() == {
        "kind": "flat",
        "observation_dim": 2,
        "features_dim": d,
        "observation_key": OBSERVATION_KEY,
        "features_key": FEATURES_KEY,
    }
    obs_d, obs_f = dict_env.reset(), flat_env.reset()
    assert dict_env.observation_space.contains(
        {k: v[0] for k, v in obs_d.items()}
    ) and flat_env.observation_space.contains(obs_f[0])
    np.testing.assert_array_equal(obs_f[:, :2], obs_d[OBSERVATION_KEY])
    np.testing.assert_array_equal(obs_f[:, 2:], obs_d[FEATURES_KEY])
    buffer_like = np.stack([obs_f, obs_f])  # (buffer_size, n_envs, dim): split strips features
    env_obs, feats = flat_env.features_layout.split(buffer_like)
    assert env_obs.shape == (2, 2, 2) and feats.shape == (2, 2, d)
    assert dict_env.features_dim == d


# ---------------------------------------------------------------------------- SB3 machinery
def test_vec_normalize_goes_outside(ti_model, embedder):
    actions = _actions()
    plain = _run(HiddenParamVecEnv(_venv(), ti_model, embedder), actions)
    normalised = VecNormalize(HiddenParamVecEnv(_venv(), ti_model, embedder))
    normalised.reset()
    for t, action in enumerate(actions):
        normalised.step(action)
        original = normalised.get_original_obs()  # what the inner wrapper returned: raw
        np.testing.assert_array_equal(original[OBSERVATION_KEY], plain[t + 1][0])
        np.testing.assert_allclose(original[FEATURES_KEY], plain[t + 1][1], atol=1e-6)
    with pytest.raises(ValueError, match=r"raw observations.*VecNormalize\(HiddenParamVecEnv"):
        HiddenParamVecEnv(VecNormalize(_venv()), ti_model, embedder)
    # a VecNormalize of rewards only leaves the observations raw: allowed inside
    HiddenParamVecEnv(VecNormalize(_venv(), norm_obs=False), ti_model, embedder)


def _train_env(ti_model, embedder, n_envs=2, layout="dict", max_steps=20):
    venv = make_vec_env(ENV_ID, n_envs=n_envs, seed=0, env_kwargs={"max_episode_steps": max_steps})
    return HiddenParamVecEnv(venv, ti_model, embedder, observation_layout=layout)


TINY_PPO = {"n_steps": 16, "batch_size": 32, "n_epochs": 1, "seed": 0, "device": "cpu"}


def test_ppo_mlp_policy_on_the_flat_layout_and_evaluate_policy(ti_model, embedder):
    venv = VecNormalize(_train_env(ti_model, embedder, layout="flat"))
    model = PPO("MlpPolicy", venv, **TINY_PPO).learn(64)
    venv.training = False
    mean, std = evaluate_policy(model, venv, n_eval_episodes=3)
    assert np.isfinite(mean) and np.isfinite(std)


def test_eval_callback(ti_model, embedder, tmp_path):
    train = VecNormalize(_train_env(ti_model, embedder), norm_obs_keys=[OBSERVATION_KEY])
    evaluation = VecNormalize(
        _train_env(ti_model, embedder, n_envs=1),
        norm_obs_keys=[OBSERVATION_KEY],
        training=False,
        norm_reward=False,
    )
    callback = EvalCallback(
        evaluation, eval_freq=16, n_eval_episodes=2, log_path=str(tmp_path), verbose=0
    )
    PPO(
        "MultiInputPolicy",
        train,
        policy_kwargs={"features_extractor_class": HiddenParamFeaturesExtractor},
        **TINY_PPO,
    ).learn(64, callback=callback)
    assert len(callback.evaluations_results) == 2
    assert all(len(r) == 2 for r in callback.evaluations_results)
    # the eval env got the training env's observation statistics (sync_envs_normalization)
    np.testing.assert_array_equal(
        evaluation.obs_rms[OBSERVATION_KEY].mean, train.obs_rms[OBSERVATION_KEY].mean
    )


# ---------------------------------------------------------------------------- replay buffers
@pytest.fixture(scope="module")
def pusher_models():
    data = collect_trajectories("HP-Pusher-v0", 16, 8, seed=0, progress_bar=False)
    model = TimeInvariantWorldModel(
        data.observation_space, data.action_space, seed=0, **TINY_WORLD_MODEL
    ).fit(data)
    return model, LatentBisimEmbedder(model, seed=0, **TINY_EMBEDDER).fit(data)


class _RecordTerminal(BaseCallback):
    """Record (buffer index, env, terminal features) at each episode end, before the
    transition is stored (``_on_step`` runs between ``env.step`` and ``_store_transition``)."""

    def __init__(self, layout: FeaturesLayout) -> None:
        super().__init__()
        self.layout = layout
        self.ends: list[tuple[int, int, np.ndarray]] = []

    def _on_step(self) -> bool:
        for env, done in enumerate(self.locals["dones"]):
            if done:
                terminal = self.locals["infos"][env]["terminal_observation"]
                features = self.layout.split(
                    {k: v[None] for k, v in terminal.items()}
                    if isinstance(terminal, dict)
                    else terminal[None]
                )[1][0]
                self.ends.append((self.model.replay_buffer.pos, env, features))
        return True


@pytest.mark.parametrize(("algo", "layout"), [(SAC, "dict"), (TD3, "flat")])
def test_replay_buffer_stores_the_terminal_features(pusher_models, algo, layout):
    model, embedder = pusher_models
    venv = HiddenParamVecEnv(
        make_vec_env("HP-Pusher-v0", n_envs=2, seed=0, env_kwargs={"max_episode_steps": 6}),
        model,
        embedder,
        observation_layout=layout,
    )
    kwargs = {}
    if layout == "dict":
        kwargs["policy_kwargs"] = {"features_extractor_class": HiddenParamFeaturesExtractor}
    agent = algo(
        "MultiInputPolicy" if layout == "dict" else "MlpPolicy",
        venv,
        learning_starts=8,
        batch_size=8,
        buffer_size=100,
        seed=0,
        device="cpu",
        **kwargs,
    )
    recorder = _RecordTerminal(venv.features_layout)
    agent.learn(24, callback=recorder)
    assert len(recorder.ends) >= 4  # 12 vector steps, episodes of 6
    buffer = agent.replay_buffer
    initial = embedder.transform(model.initial_memory(1))[0]
    for pos, env, features in recorder.ends:
        _, stored_next = venv.features_layout.split(
            {k: v[pos, env] for k, v in buffer.next_observations.items()}
            if layout == "dict"
            else buffer.next_observations[pos, env]
        )
        np.testing.assert_allclose(stored_next, features, atol=1e-6)
        assert np.abs(stored_next - initial).max() > 1e-4  # not the next episode's features
        assert buffer.dones[pos, env] == 1
        if pos + 1 < buffer.pos:  # the next stored observation starts a new episode
            _, stored_obs = venv.features_layout.split(
                {k: v[pos + 1, env] for k, v in buffer.observations.items()}
                if layout == "dict"
                else buffer.observations[pos + 1, env]
            )
            np.testing.assert_allclose(stored_obs, initial, atol=ATOL)


# ---------------------------------------------------------------------------- save and load
def test_save_load_round_trip(ti_model, embedder, tmp_path):
    path = tmp_path / "wrapper.safetensors"
    venv = HiddenParamVecEnv(_venv(), ti_model, embedder, observation_layout="flat", hold_after=50)
    venv.save(path)
    arrays, metadata = load_archive(path, "HiddenParamVecEnv")  # safetensors + JSON only
    assert set(arrays) == {"world_model", "embedder"}
    assert metadata["settings"] == {
        "features": "embedding",
        "observation_layout": "flat",
        "observation_key": OBSERVATION_KEY,
        "features_key": FEATURES_KEY,
        "hold_after": 50,
    }
    loaded = HiddenParamVecEnv.load(path, _venv(), device="cpu")
    assert loaded.features_layout == venv.features_layout and loaded.hold_limit == 50
    actions = _actions()
    for a, b in zip(_run(venv, actions), _run(loaded, actions), strict=True):
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
    # memory features need no embedder, and save none
    HiddenParamVecEnv(_venv(), ti_model, features="memory").save(path)
    assert set(load_archive(path, "HiddenParamVecEnv")[0]) == {"world_model"}
    assert HiddenParamVecEnv.load(path, _venv()).embedder is None


def test_load_refuses_a_mismatched_venv(ti_model, embedder, tmp_path):
    path = tmp_path / "wrapper.safetensors"
    HiddenParamVecEnv(_venv(), ti_model, embedder).save(path)
    other = DummyVecEnv([lambda: gym.make("CartPole-v1")])
    with pytest.raises(ValueError, match=r"cannot wrap this venv with .*wrapper\.safetensors") as e:
        HiddenParamVecEnv.load(path, other)
    assert "(4,)" in str(e.value) and "(2,)" in str(e.value)
    ti_model.save(tmp_path / "wm.safetensors")
    with pytest.raises(ValueError, match="'TimeInvariantWorldModel' archive, expected"):
        HiddenParamVecEnv.load(tmp_path / "wm.safetensors", _venv())


# ---------------------------------------------------------------------------- bad input
def test_mismatched_spaces_name_both(ti_model, embedder):
    uav = DummyVecEnv([lambda: gym.make("HP-UAV-v0")])
    with pytest.raises(
        ValueError, match=r"observation_space is Box\(shape=\(14,\).*fitted on .*Box\(shape=\(2,\)"
    ):
        HiddenParamVecEnv(uav, ti_model, embedder)
    continuous = DummyVecEnv([lambda: gym.make("MountainCarContinuous-v0")])  # obs (2,) too
    with pytest.raises(
        ValueError,
        match=r"action_space is Box\(shape=\(1,\).*fitted with action_space Discrete\(3\)",
    ):
        HiddenParamVecEnv(continuous, ti_model, embedder)
    twice = HiddenParamVecEnv(_venv(), ti_model, embedder)
    with pytest.raises(ValueError, match="observation_space is Dict"):
        HiddenParamVecEnv(twice, ti_model, embedder)


def test_embedder_of_another_world_model(ti_model, baseline_model, embedder):
    with pytest.raises(ValueError, match="embedder was fitted on another world model"):
        HiddenParamVecEnv(_venv(), baseline_model, embedder)
    # a loaded copy of the same world model is the same model (same weights digest)
    import copy

    HiddenParamVecEnv(_venv(), copy.deepcopy(ti_model), embedder)


def test_other_bad_arguments(ti_model, embedder, hp_data):
    with pytest.raises(TypeError, match=r"must be a stable_baselines3 VecEnv.*make_vec_env"):
        HiddenParamVecEnv(gym.make(ENV_ID), ti_model, embedder)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="features='embedding' needs the embedder"):
        HiddenParamVecEnv(_venv(), ti_model)
    with pytest.raises(ValueError, match="does not use the embedder"):
        HiddenParamVecEnv(_venv(), ti_model, embedder, features="memory")
    with pytest.raises(ValueError, match="features must be one of"):
        HiddenParamVecEnv(_venv(), ti_model, embedder, features="z")
    with pytest.raises(ValueError, match="observation_layout must be one of"):
        HiddenParamVecEnv(_venv(), ti_model, embedder, observation_layout="tuple")
    with pytest.raises(ValueError, match="hold_after must be an integer >= 0"):
        HiddenParamVecEnv(_venv(), ti_model, embedder, hold_after=-1)
    with pytest.raises(ValueError, match="hold_after must be 'train_horizon', a number"):
        HiddenParamVecEnv(_venv(), ti_model, embedder, hold_after="never")
    with pytest.raises(ValueError, match="must differ"):
        HiddenParamVecEnv(_venv(), ti_model, embedder, features_key=OBSERVATION_KEY)
    unfitted = TimeInvariantWorldModel(
        hp_data.observation_space, hp_data.action_space, **TINY_WORLD_MODEL
    )
    with pytest.raises(ValueError, match="not fitted yet"):
        HiddenParamVecEnv(_venv(), unfitted, embedder)
    venv = HiddenParamVecEnv(_venv(), ti_model, embedder)
    venv.step_async(np.zeros(2, dtype=np.int64))
    with pytest.raises(RuntimeError, match="call reset"):
        venv.step_wait()

    def broken() -> gym.Env:
        env = gym.make(ENV_ID)
        return gym.wrappers.TransformObservation(env, lambda o: o * np.nan, env.observation_space)

    venv = HiddenParamVecEnv(DummyVecEnv([_make(ENV_ID, 5, 0), broken]), ti_model, embedder)
    with pytest.raises(ValueError, match=r"sub-env 1 returned a non-finite observation"):
        venv.reset()


# ---------------------------------------------------------------------------- example
def test_example_quick_run(tmp_path):
    result = run_script(
        "examples/ppo_with_hidden_param_features.py", ["--quick", "--out", tmp_path]
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "PPO.load round trip: same actions: True" in result.stdout
    assert (tmp_path / "ppo.zip").is_file()
    assert (tmp_path / "hidden_param_vec_env.safetensors").is_file()


# ---------------------------------------------------------------------------- the NumPy step
@pytest.mark.parametrize("models", ["mountain_car", "pusher"])
@pytest.mark.parametrize("features", ["embedding", "time_invariant_memory", "memory"])
def test_numpy_step_equals_the_torch_step(ti_model, embedder, pusher_models, models, features):
    """Discrete (mountain car) and Box (pusher) actions: the NumPy step and features agree
    with memory_step_tensor and transform_tensor to float32 rounding."""
    import torch as th

    from sb3_hiddenparam.sb3.numpy_step import NumpyMemoryStep

    model, emb = (ti_model, embedder) if models == "mountain_car" else pusher_models
    emb = emb if features == "embedding" else None
    step = NumpyMemoryStep.build(model, emb, features)
    assert step is not None
    rng = np.random.default_rng(0)
    n, obs_dim = 7, model.obs_dim
    obs = rng.normal(size=(n, obs_dim)).astype(np.float32)
    next_obs = (obs + 0.1 * rng.normal(size=(n, obs_dim))).astype(np.float32)
    if models == "mountain_car":
        act = rng.integers(0, 3, n)
    else:
        act = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
    memory = rng.normal(scale=0.5, size=(n, model.hidden_size)).astype(np.float32)
    expected = model.memory_step(memory, obs, act, next_obs)
    got = step.step(memory, obs, act, next_obs)
    assert got.dtype == np.float32
    np.testing.assert_allclose(got, expected, atol=2e-6)
    with th.inference_mode():
        tensor = th.as_tensor(expected)
        if features == "embedding":
            want = emb.transform_tensor(tensor).numpy()
        elif features == "time_invariant_memory":
            want = expected[:, : model.invariant_size]
        else:
            want = expected
    np.testing.assert_allclose(step.features_of(expected), want, atol=2e-6)


def test_the_torch_step_still_runs_where_numpy_does_not(ti_model, embedder, monkeypatch):
    """With no NumPy step (a model on a GPU, or a layer it does not know), the wrapper keeps
    the memories as tensors and gives the same features."""
    from sb3_hiddenparam.sb3 import numpy_step

    actions = _actions(n_envs=3)
    fast = HiddenParamVecEnv(_venv(steps=(5, 8, 3)), ti_model, embedder, hold_after=3)
    assert fast._numpy_step is not None and isinstance(fast.memory, np.ndarray)
    monkeypatch.setattr(numpy_step.NumpyMemoryStep, "build", classmethod(lambda *a: None))
    slow = HiddenParamVecEnv(_venv(steps=(5, 8, 3)), ti_model, embedder, hold_after=3)
    assert slow._numpy_step is None
    for (_, f_fast, d_fast, _), (_, f_slow, d_slow, _) in zip(
        _run(fast, actions), _run(slow, actions), strict=True
    ):
        np.testing.assert_array_equal(d_fast, d_slow)
        np.testing.assert_allclose(f_fast, f_slow, atol=ATOL)
    np.testing.assert_allclose(fast.memory, slow.memory, atol=ATOL)
