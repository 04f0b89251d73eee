"""TrajectoryDataset.from_buffer on SB3 buffers filled by hand from stepped envs: replay and
rollout buffers split into episodes, Dict keys, stripped features, un-normalised observations,
the env's actions, bad input."""

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
import torch as th
from buffer_helpers import (
    ENV_ID,
    assert_same_trajectories,
    dataset_from_pieces,
    env_stream,
    split_episodes,
)
from conftest import TINY_WORLD_MODEL
from gymnasium import spaces
from stable_baselines3.common.buffers import (
    DictReplayBuffer,
    DictRolloutBuffer,
    ReplayBuffer,
    RolloutBuffer,
)
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_hiddenparam import TimeInvariantWorldModel, TrajectoryDataset

N_STEPS = 15
STREAMS = [env_stream(0, N_STEPS, 4), env_stream(1, N_STEPS, 3)]
ENV = gym.make(ENV_ID)
OBS_SPACE, ACT_SPACE = ENV.observation_space, ENV.action_space
#: the features a HiddenParamVecEnv would add: 3 numbers per step
FEATURES = np.random.default_rng(0).normal(size=(N_STEPS, 2, 3)).astype(np.float32)


def test_streams_have_terminations_and_timeouts():
    for stream in STREAMS:
        dones = [t[3] for t in stream]
        timeouts = [t[4] for t in stream]
        assert any(timeouts) and any(d and not t for d, t in zip(dones, timeouts, strict=True))
        assert not dones[-1]  # the last episode is unfinished


def observations(step: int, field: int, layout: str = "none"):
    """Row ``step`` of both streams' observations (field 0) or next observations (2)."""
    obs = np.stack([stream[step][field] for stream in STREAMS])
    if layout == "flat":
        return np.concatenate([obs, FEATURES[step]], axis=1)
    if layout == "dict":
        return {"observation": obs, "hidden_params": FEATURES[step]}
    return obs


def obs_space(layout: str = "none") -> spaces.Space:
    features = spaces.Box(-np.inf, np.inf, (3,), np.float32)
    if layout == "flat":
        low = np.concatenate([OBS_SPACE.low, features.low])
        return spaces.Box(low, np.concatenate([OBS_SPACE.high, features.high]))
    if layout == "dict":
        return spaces.Dict({"observation": OBS_SPACE, "hidden_params": features})
    return OBS_SPACE


def filled_buffer(capacity: int, optimize_memory_usage: bool = False, layout: str = "none"):
    """A 2-env replay buffer with ``capacity`` slots per env, fed STREAMS in lockstep."""
    cls = DictReplayBuffer if layout == "dict" else ReplayBuffer
    buffer = cls(
        capacity * 2,
        obs_space(layout),
        ACT_SPACE,
        device="cpu",
        n_envs=2,
        optimize_memory_usage=optimize_memory_usage,
        handle_timeout_termination=not optimize_memory_usage,
    )
    for t, step in enumerate(zip(*STREAMS, strict=True)):
        buffer.add(
            observations(t, 0, layout),
            observations(t, 2, layout),
            np.array([s[1] for s in step]),
            np.zeros(2, np.float32),
            np.array([s[3] for s in step]),
            [{"TimeLimit.truncated": s[4]} for s in step],
        )
    return buffer


def filled_rollout(capacity: int = N_STEPS, layout: str = "none", normalize=None):
    """A 2-env rollout buffer fed the first ``capacity`` steps of STREAMS, as PPO adds them
    (``episode_starts``: the previous step was done)."""
    cls = DictRolloutBuffer if layout == "dict" else RolloutBuffer
    buffer = cls(capacity, obs_space(layout), ACT_SPACE, device="cpu", n_envs=2)
    starts = np.ones(2, np.float32)
    for t in range(capacity):
        obs = observations(t, 0, layout)
        if normalize is not None:
            obs = normalize(obs)
        actions = np.array([stream[t][1] for stream in STREAMS])
        buffer.add(obs, actions, np.zeros(2), starts, th.zeros(2), th.zeros(2))
        starts = np.array([stream[t][3] for stream in STREAMS], np.float32)
    return buffer


def expected(stream_steps: slice = slice(None), rollout: bool = False, **kwargs):
    pieces = [p for s in STREAMS for p in split_episodes(s[stream_steps], rollout=rollout)]
    return dataset_from_pieces(pieces, OBS_SPACE, ACT_SPACE, **kwargs)


# ---------------------------------------------------------------------- replay buffers
@pytest.mark.parametrize("capacity", [20, N_STEPS, 10, 4])
@pytest.mark.parametrize("optimized", [False, True])
def test_replay_buffer(capacity, optimized):
    buffer = filled_buffer(capacity, optimize_memory_usage=optimized)
    assert buffer.full == (N_STEPS >= capacity)
    data = TrajectoryDataset.from_buffer(buffer, metadata={"algo": "test"})
    kept = (capacity - 1 if optimized else capacity) if buffer.full else N_STEPS
    pieces = [p for s in STREAMS for p in split_episodes(s[-kept:])]
    if optimized:  # the last next observation of an ended episode is overwritten by the reset
        pieces = [p[:-1] if p[-1][3] else p for p in pieces]
    assert_same_trajectories(data, dataset_from_pieces([p for p in pieces if p], *ENV_SPACES))
    assert data.metadata == {"source": "replay_buffer", "algo": "test"}
    assert data.hidden_params.shape == (len(data), 0)
    # a bare buffer does not know the env's names: the defaults, unless given
    assert data.observation_names == ("x0", "x1")
    named = TrajectoryDataset.from_buffer(buffer, observation_names=("position", "velocity"))
    assert named.observation_names == ("position", "velocity")
    # the 0.1 name is an alias
    assert_same_trajectories(TrajectoryDataset.from_replay_buffer(buffer), data)


ENV_SPACES = (OBS_SPACE, ACT_SPACE)


def test_replay_buffer_splits_at_timeouts_not_in_dones():
    """Time-outs end an episode even where a buffer was given ``done=terminated`` only."""
    buffer = filled_buffer(20)
    buffer.dones[buffer.timeouts > 0] = 0
    assert_same_trajectories(TrajectoryDataset.from_buffer(buffer), expected())


def test_horizon_min_length_and_complete_episodes():
    buffer = filled_buffer(20)
    whole = TrajectoryDataset.from_buffer(buffer)
    cut = TrajectoryDataset.from_buffer(buffer, horizon=2)
    assert cut.horizon == 2 and cut.lengths.max() <= 2
    assert cut.lengths.sum() == whole.lengths.sum() == 2 * N_STEPS
    np.testing.assert_array_equal(cut.observations[0, :2], whole.observations[0, :2])
    long = TrajectoryDataset.from_buffer(buffer, min_length=2)
    assert long.lengths.min() >= 2 and len(long) == (whole.lengths >= 2).sum()
    with pytest.raises(ValueError, match="holds no episode piece with at least 100 transitions"):
        TrajectoryDataset.from_buffer(buffer, min_length=100)
    # complete: all but each stream's unfinished last episode; none once the buffer wrapped
    complete = TrajectoryDataset.from_buffer(buffer, complete_episodes=True)
    pieces = [p for s in STREAMS for p in split_episodes(s, complete=True)]
    assert_same_trajectories(complete, dataset_from_pieces(pieces, *ENV_SPACES))
    wrapped = filled_buffer(3)
    assert len(TrajectoryDataset.from_buffer(wrapped)) > 0
    with pytest.raises(ValueError, match=r"holds no complete episode \(from a reset to its end\)"):
        TrajectoryDataset.from_buffer(wrapped, complete_episodes=True)


def test_discrete_with_start():
    """Padding must be a valid action: ``start`` for ``Discrete(n, start)``."""
    space = spaces.Discrete(3, start=1)
    buffer = ReplayBuffer(10, spaces.Box(-1, 1, (2,), np.float32), space, device="cpu")
    for t in range(5):
        obs = np.full((1, 2), t / 10, np.float32)
        buffer.add(obs, obs + 0.1, np.array([1 + t % 3]), np.zeros(1), np.array([t == 1]), [{}])
    data = TrajectoryDataset.from_buffer(buffer)
    np.testing.assert_array_equal(data.lengths, [2, 3])
    np.testing.assert_array_equal(data.actions, [[1, 2, 1], [3, 1, 2]])
    assert data.action_space == space


# ---------------------------------------------------------------------- rollout buffers
@pytest.mark.parametrize("flattened", [False, True])
def test_rollout_buffer(flattened):
    buffer = filled_rollout()
    if flattened:  # what PPO's train() leaves: get() swaps and flattens the arrays
        next(buffer.get(batch_size=4))
        assert buffer.generator_ready and buffer.observations.shape == (2 * N_STEPS, 2)
    data = TrajectoryDataset.from_buffer(buffer, normalized=False)
    assert_same_trajectories(data, expected(rollout=True))
    assert data.metadata == {"source": "rollout_buffer"}
    complete = TrajectoryDataset.from_buffer(buffer, normalized=False, complete_episodes=True)
    pieces = [p for s in STREAMS for p in split_episodes(s, rollout=True, complete=True)]
    assert_same_trajectories(complete, dataset_from_pieces(pieces, *ENV_SPACES))


def test_partly_filled_rollout_buffer():
    buffer = RolloutBuffer(20, OBS_SPACE, ACT_SPACE, device="cpu", n_envs=2)
    with pytest.raises(ValueError, match="the rollout buffer is empty: it holds 0 transitions"):
        TrajectoryDataset.from_buffer(buffer, normalized=False)
    filled = filled_rollout(capacity=7)
    buffer.observations[:7], buffer.actions[:7] = filled.observations, filled.actions
    buffer.episode_starts[:7], buffer.pos = filled.episode_starts, 7
    data = TrajectoryDataset.from_buffer(buffer, normalized=False)
    assert_same_trajectories(data, expected(slice(0, 7), rollout=True))


def test_rollout_buffer_clips_box_actions():
    """PPO stores its Gaussian sample; the env got it clipped to the bounds."""
    space = spaces.Box(-1.0, 1.0, (2,), np.float32)
    buffer = RolloutBuffer(3, OBS_SPACE, space, device="cpu")
    sampled = np.array([[0.5, -3.0], [2.0, 0.25], [0.0, 0.0]], np.float32)
    for t in range(3):
        buffer.add(np.zeros((1, 2)), sampled[t : t + 1], np.zeros(1), np.zeros(1), *th.zeros(2, 1))
    data = TrajectoryDataset.from_buffer(buffer, normalized=False)
    np.testing.assert_array_equal(data.actions[0], [[0.5, -1.0], [1.0, 0.25]])
    squashed = TrajectoryDataset.from_buffer(buffer, normalized=False, scaled_actions=True)
    np.testing.assert_array_equal(squashed.actions[0], sampled[:2])  # [-1, 1]: unchanged


# ---------------------------------------------------------------------- features, Dict keys
@pytest.mark.parametrize("kind", ["replay", "rollout"])
def test_dict_buffers(kind):
    if kind == "replay":
        buffer, plain = filled_buffer(20, layout="dict"), expected()
    else:
        buffer, plain = filled_rollout(layout="dict"), expected(rollout=True)
    options = {"normalized": False} if kind == "rollout" else {}
    data = TrajectoryDataset.from_buffer(buffer, **options)
    assert_same_trajectories(data, plain)
    assert data.metadata["observation_key"] == "observation"
    features = TrajectoryDataset.from_buffer(buffer, observation_key="hidden_params", **options)
    assert features.obs_dim == 3
    np.testing.assert_array_equal(features.lengths, plain.lengths)
    np.testing.assert_array_equal(features.observations[0, :2], FEATURES[:2, 0])
    with pytest.raises(
        ValueError, match=r"observation_key must be one of \['hidden_params', 'obse"
    ):
        TrajectoryDataset.from_buffer(buffer, observation_key="obs", **options)


def test_dict_buffer_without_the_default_key():
    space = spaces.Dict({"position": OBS_SPACE, "goal": OBS_SPACE})
    buffer = DictReplayBuffer(4, space, ACT_SPACE, device="cpu")
    obs = {"position": np.zeros((1, 2)), "goal": np.ones((1, 2))}
    buffer.add(obs, obs, np.array([1]), np.zeros(1), np.array([False]), [{}])
    message = r"a Dict with keys \['goal', 'position'\] and no 'observation': pass observation_key"
    with pytest.raises(ValueError, match=message):
        TrajectoryDataset.from_buffer(buffer)
    data = TrajectoryDataset.from_buffer(buffer, observation_key="goal")
    np.testing.assert_array_equal(data.observations[0], np.ones((2, 2)))


def test_flat_features_are_stripped_only_when_asked():
    buffer = filled_buffer(20, layout="flat")
    data = TrajectoryDataset.from_buffer(buffer, observation_space=OBS_SPACE, strip_features=True)
    assert_same_trajectories(data, expected())
    assert data.observation_space == OBS_SPACE
    model = TimeInvariantWorldModel(OBS_SPACE, ACT_SPACE, **TINY_WORLD_MODEL)
    message = (
        r"the replay buffer's observations have 5 entries \(Box.*\), the model's "
        r"observation_space Box.* has 2; if it was filled through HiddenParamVecEnv .* pass "
        r"strip_features=True to keep the first 2 entries"
    )
    with pytest.raises(ValueError, match=message):
        model.fit(buffer)
    small = TimeInvariantWorldModel(spaces.Box(-1, 1, (7,)), ACT_SPACE, **TINY_WORLD_MODEL)
    with pytest.raises(ValueError, match=r"have 5 entries \(Box.*\), the model's .* has 7$"):
        small.fit(buffer, strip_features=True)
    with pytest.raises(ValueError, match="strip_features=True needs observation_space"):
        TrajectoryDataset.from_buffer(buffer, strip_features=True)


# ---------------------------------------------------------------------- normalisation
def frozen_vec_normalize(space: spaces.Space = OBS_SPACE, **kwargs) -> VecNormalize:
    """A VecNormalize with fixed statistics (training=False), as after a warm-up."""
    env = gym.make(ENV_ID)
    env.observation_space = space
    vec = VecNormalize(DummyVecEnv([lambda: env]), training=False, **kwargs)
    rms = vec.obs_rms["observation"] if isinstance(vec.obs_rms, dict) else vec.obs_rms
    rms.mean, rms.var = np.array([-0.5, 0.01]), np.array([0.04, 1e-4])
    if isinstance(vec.obs_rms, dict):  # the features' statistics
        vec.obs_rms["hidden_params"].mean = np.full(3, 2.0)
    return vec


@pytest.mark.parametrize("layout", ["none", "dict"])
def test_rollout_buffer_un_normalised(layout):
    vec = frozen_vec_normalize(obs_space(layout))
    buffer = filled_rollout(layout=layout, normalize=vec.normalize_obs)
    data = TrajectoryDataset.from_buffer(buffer, vec_normalize=vec)
    assert_same_trajectories(data, expected(rollout=True), atol=1e-6)
    stored = buffer.observations["observation"] if layout == "dict" else buffer.observations
    assert np.abs(stored[:, :, 1]).max() > 1.0  # it did hold normalised observations
    # said the wrong way round: the normalised values, not the raw ones
    wrong = TrajectoryDataset.from_buffer(buffer, normalized=False)
    assert np.abs(wrong.observations - data.observations).max() > 0.1


def test_normalisation_must_be_said_for_a_bare_rollout_buffer():
    buffer = filled_rollout()
    with pytest.raises(ValueError, match="a RolloutBuffer holds the observations the policy saw"):
        TrajectoryDataset.from_buffer(buffer)
    with pytest.raises(ValueError, match=r"normalized=True: .* pass the VecNormalize"):
        TrajectoryDataset.from_buffer(buffer, normalized=True)
    with pytest.raises(ValueError, match=r"normalized=False says .* but vec_normalize was given"):
        TrajectoryDataset.from_buffer(
            buffer, normalized=False, vec_normalize=frozen_vec_normalize()
        )
    with pytest.raises(TypeError, match="vec_normalize must be the stable_baselines3 VecNormal"):
        TrajectoryDataset.from_buffer(buffer, vec_normalize="VecNormalize")
    with pytest.raises(ValueError, match=r"vec_normalize has observation_space Dict\(.*the buf"):
        TrajectoryDataset.from_buffer(buffer, vec_normalize=frozen_vec_normalize(obs_space("dict")))


def test_warnings_for_approximate_raw_observations():
    vec = frozen_vec_normalize(clip_obs=1.5)
    buffer = filled_rollout(normalize=vec.normalize_obs)
    with pytest.warns(UserWarning, match=r"entries are at \+-clip_obs=1.5: VecNormalize clipped"):
        TrajectoryDataset.from_buffer(buffer, vec_normalize=vec)
    vec = frozen_vec_normalize()
    vec.training = True
    with pytest.warns(UserWarning, match=r"updating its statistics \(training=True\)"):
        TrajectoryDataset.from_buffer(
            filled_rollout(normalize=vec.normalize_obs), vec_normalize=vec
        )


def test_replay_buffer_un_normalised_when_asked():
    """SB3 stores raw observations in replay buffers; one filled with normalised ones can say so."""
    vec = frozen_vec_normalize()
    buffer = filled_buffer(20)
    vec.clip_obs = 0.1  # raw positions reach -1.13: not normalised by vec
    with pytest.raises(
        ValueError, match=r"reach 1.13 in absolute value, beyond vec_normalize.clip_obs"
    ):
        TrajectoryDataset.from_buffer(buffer, vec_normalize=vec)
    vec.clip_obs = 10.0
    for name in ("observations", "next_observations"):
        setattr(buffer, name, vec.normalize_obs(getattr(buffer, name)))
    data = TrajectoryDataset.from_buffer(buffer, vec_normalize=vec)
    assert_same_trajectories(data, expected(), atol=1e-6)


# ---------------------------------------------------------------------- actions
def pendulum_buffer(scale: bool) -> tuple[ReplayBuffer, np.ndarray]:
    """Pendulum (torque in [-2, 2]) stepped with random actions, stored scaled to [-1, 1] as
    SAC does (``scale``) or as they are."""
    env = gym.make("Pendulum-v1", max_episode_steps=3)
    buffer = ReplayBuffer(10, env.observation_space, env.action_space, device="cpu")
    obs, _ = env.reset(seed=0)
    taken = []
    for _ in range(5):
        action = env.action_space.sample()
        taken.append(action)
        next_obs, _, terminated, truncated, _ = env.step(action)
        stored = 2.0 * ((action + 2.0) / 4.0) - 1.0 if scale else action  # policy.scale_action
        done = terminated or truncated
        info = {"TimeLimit.truncated": truncated}
        buffer.add(obs, next_obs, stored, np.zeros(1), np.array([done]), [info])
        obs = env.reset()[0] if done else next_obs
    return buffer, np.array(taken)


@pytest.mark.parametrize("scale", [True, False])
def test_replay_buffer_box_actions(scale):
    buffer, taken = pendulum_buffer(scale)
    message = r"store Box actions scaled to \[-1, 1\], not in the action space Box\(-2.0, 2.0"
    with pytest.raises(ValueError, match=message):
        TrajectoryDataset.from_buffer(buffer)
    data = TrajectoryDataset.from_buffer(buffer, scaled_actions=scale)
    np.testing.assert_array_equal(data.lengths, [3, 2])
    assert data.actions.shape == (2, 3, 1) and data.actions.dtype == np.float32
    np.testing.assert_allclose(data.actions[data.transition_mask], taken, atol=1e-6)


# ---------------------------------------------------------------------- fit and bad input
def test_fit_reads_buffers_as_from_buffer_does():
    buffer = filled_buffer(20)
    model = TimeInvariantWorldModel(OBS_SPACE, ACT_SPACE, **TINY_WORLD_MODEL)
    direct = model.fit(buffer, horizon=4).network.state_dict()
    data = TrajectoryDataset.from_buffer(buffer, observation_space=OBS_SPACE, horizon=4)
    converted = model.fit(data).network.state_dict()
    for name, value in direct.items():
        th.testing.assert_close(value, converted[name], rtol=0, atol=0)


@pytest.mark.parametrize(
    "data", [[1, 2], pd.DataFrame({"a": [1.0]}), np.zeros((4, 3, 2)), None, "buffer.pkl"]
)
def test_fit_refuses_other_data(data):
    model = TimeInvariantWorldModel(OBS_SPACE, ACT_SPACE, **TINY_WORLD_MODEL)
    message = r"data must be a TrajectoryDataset or an SB3 ReplayBuffer, DictReplayBuffer, .*; got"
    with pytest.raises(TypeError, match=message):
        model.fit(data)


def test_fit_option_errors():
    model = TimeInvariantWorldModel(OBS_SPACE, ACT_SPACE, **TINY_WORLD_MODEL)
    data = expected()
    with pytest.raises(TypeError, match="apply only when data is an SB3 buffer or algorithm"):
        model.fit(data, horizon=4)
    message = "TimeInvariantWorldModel.fit got an unexpected keyword argument 'checkpoint_pth'"
    with pytest.raises(TypeError, match=message):
        model.fit(filled_buffer(20), checkpoint_pth="x")
    with pytest.raises(ValueError, match="observation_key='observation' is for a buffer with Dict"):
        model.fit(filled_buffer(20), observation_key="observation")
    with pytest.raises(ValueError, match="horizon must be an integer >= 1, got 0"):
        model.fit(filled_buffer(20), horizon=0)


def test_fit_refuses_other_spaces():
    box = TimeInvariantWorldModel(OBS_SPACE, spaces.Box(-1, 1, (3,)), **TINY_WORLD_MODEL)
    with pytest.raises(ValueError, match=r"data has action_space Discrete\(3\), the model Box"):
        box.fit(filled_buffer(20))
    wide = TimeInvariantWorldModel(spaces.Box(-1, 1, (4,)), ACT_SPACE, **TINY_WORLD_MODEL)
    with pytest.raises(ValueError, match=r"observations have 2 entries .* the model's .* has 4"):
        wide.fit(filled_buffer(20))
    image = spaces.Box(0, 255, (4, 4), np.uint8)
    buffer = ReplayBuffer(4, image, ACT_SPACE, device="cpu")
    with pytest.raises(TypeError, match=r"observation_space must be a 1-D gymnasium\.spaces\.Box"):
        TrajectoryDataset.from_buffer(buffer)
    with pytest.raises(ValueError, match="the replay buffer is empty: it holds 0 transitions"):
        TrajectoryDataset.from_buffer(ReplayBuffer(4, OBS_SPACE, ACT_SPACE, device="cpu"))
