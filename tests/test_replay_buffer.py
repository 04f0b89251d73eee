"""TrajectoryDataset.from_replay_buffer: SB3 replay buffers split into episodes."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer

import gym_hp_envs  # noqa: F401  (registers HP-MountainCar-v0)
from sb3_hiddenparam import TrajectoryDataset

ENV_ID = "HP-MountainCar-v0"


def env_stream(seed: int, n_steps: int, max_episode_steps: int) -> list[tuple]:
    """
    ``n_steps`` consecutive transitions ``(obs, action, next_obs, done, timeout)`` of one
    HP-MountainCar env: even episodes start next to the goal and push right (they terminate),
    odd ones act at random and time out after ``max_episode_steps``.
    """
    env = gym.make(ENV_ID, max_episode_steps=max_episode_steps)
    rng = np.random.default_rng(seed)
    near_goal = {"low": 0.49, "high": 0.4999}
    episode = 0
    obs, _ = env.reset(seed=seed, options=near_goal)
    stream = []
    for _ in range(n_steps):
        action = 2 if episode % 2 == 0 else int(rng.integers(3))
        next_obs, _, terminated, truncated, _ = env.step(action)
        stream.append(
            (obs, action, next_obs, terminated or truncated, truncated and not terminated)
        )
        if terminated or truncated:
            episode += 1
            obs, _ = env.reset(options=near_goal if episode % 2 == 0 else None)
        else:
            obs = next_obs
    return stream


N_STEPS = 15
STREAMS = [env_stream(0, N_STEPS, 4), env_stream(1, N_STEPS, 3)]


def test_streams_have_terminations_and_timeouts():
    for stream in STREAMS:
        dones = [t[3] for t in stream]
        timeouts = [t[4] for t in stream]
        assert any(timeouts) and any(d and not t for d, t in zip(dones, timeouts, strict=True))
        assert not dones[-1]  # the last episode is unfinished


def filled_buffer(capacity: int, optimize_memory_usage: bool = False) -> ReplayBuffer:
    """A 2-env ReplayBuffer with ``capacity`` slots per env, fed STREAMS in lockstep."""
    env = gym.make(ENV_ID)
    buffer = ReplayBuffer(
        capacity * 2,
        env.observation_space,
        env.action_space,
        device="cpu",
        n_envs=2,
        optimize_memory_usage=optimize_memory_usage,
        handle_timeout_termination=not optimize_memory_usage,
    )
    for step in zip(*STREAMS, strict=True):
        buffer.add(
            np.stack([s[0] for s in step]),
            np.stack([s[2] for s in step]),
            np.array([s[1] for s in step]),
            np.zeros(2, np.float32),
            np.array([s[3] for s in step]),
            [{"TimeLimit.truncated": s[4]} for s in step],
        )
    return buffer


def expected_pieces(capacity: int, optimized: bool) -> list[list[tuple]]:
    """Episodes (lists of transitions) of each env, env 0 first, oldest first."""
    full = N_STEPS >= capacity
    kept = (capacity - 1 if optimized else capacity) if full else N_STEPS
    pieces = []
    for stream in STREAMS:
        current: list[tuple] = []
        for transition in stream[-kept:]:
            current.append(transition)
            if transition[3]:
                # with optimize_memory_usage, the last next observation of an episode is lost
                pieces.append(current[:-1] if optimized else current)
                current = []
        pieces.append(current)
    return [p for p in pieces if p]


@pytest.mark.parametrize("capacity", [20, N_STEPS, 10, 4])
@pytest.mark.parametrize("optimized", [False, True])
def test_from_replay_buffer(capacity, optimized):
    buffer = filled_buffer(capacity, optimize_memory_usage=optimized)
    assert buffer.full == (N_STEPS >= capacity)
    if not optimized:
        assert buffer.timeouts.any()
    data = TrajectoryDataset.from_replay_buffer(buffer, metadata={"algo": "test"})
    pieces = expected_pieces(capacity, optimized)
    np.testing.assert_array_equal(data.lengths, [len(p) for p in pieces])
    assert data.horizon == max(len(p) for p in pieces)
    assert data.action_space == buffer.action_space and data.actions.shape == (
        len(pieces),
        data.horizon,
    )
    assert data.metadata == {"source": "replay_buffer", "algo": "test"}
    assert data.hidden_params.shape == (len(pieces), 0)
    for i, piece in enumerate(pieces):
        length = len(piece)
        np.testing.assert_array_equal(data.observations[i, :length], [t[0] for t in piece])
        np.testing.assert_array_equal(data.actions[i, :length], [t[1] for t in piece])
        # the final observation, then padding: it repeats, actions are zero
        np.testing.assert_array_equal(
            data.observations[i, length:],
            np.broadcast_to(piece[-1][2], (data.horizon + 1 - length, 2)),
        )
        np.testing.assert_array_equal(data.actions[i, length:], 0)


def test_from_replay_buffer_horizon_and_min_length():
    buffer = filled_buffer(20)
    whole = TrajectoryDataset.from_replay_buffer(buffer)
    cut = TrajectoryDataset.from_replay_buffer(buffer, horizon=2)
    assert cut.horizon == 2 and cut.lengths.max() <= 2
    assert cut.lengths.sum() == whole.lengths.sum() == 2 * N_STEPS
    np.testing.assert_array_equal(cut.observations[0, :2], whole.observations[0, :2])
    long = TrajectoryDataset.from_replay_buffer(buffer, min_length=2)
    assert long.lengths.min() >= 2
    assert len(long) == (whole.lengths >= 2).sum()
    with pytest.raises(ValueError, match="at least 100"):
        TrajectoryDataset.from_replay_buffer(buffer, min_length=100)


def test_from_replay_buffer_box_actions():
    env = gym.make("Pendulum-v1", max_episode_steps=3)
    buffer = ReplayBuffer(20, env.observation_space, env.action_space, device="cpu", n_envs=2)
    envs = [gym.make("Pendulum-v1", max_episode_steps=3) for _ in range(2)]
    obs = np.stack([e.reset(seed=i)[0] for i, e in enumerate(envs)])
    actions_added = []
    for _ in range(7):
        action = np.stack([e.action_space.sample() for e in envs])
        actions_added.append(action)
        steps = [e.step(a) for e, a in zip(envs, action, strict=True)]
        next_obs = np.stack([s[0] for s in steps])
        dones = np.array([s[2] or s[3] for s in steps])
        buffer.add(
            obs,
            next_obs,
            action,
            np.zeros(2),
            dones,
            [{"TimeLimit.truncated": s[3]} for s in steps],
        )
        obs = np.stack(
            [e.reset()[0] if d else o for e, d, o in zip(envs, dones, next_obs, strict=True)]
        )
    data = TrajectoryDataset.from_replay_buffer(buffer)
    np.testing.assert_array_equal(data.lengths, [3, 3, 1, 3, 3, 1])
    assert data.actions.shape == (6, 3, 1) and data.actions.dtype == np.float32
    assert isinstance(data.action_space, spaces.Box) and data.obs_dim == 3
    np.testing.assert_array_equal(data.actions[0, :, 0], [a[0, 0] for a in actions_added[:3]])
    np.testing.assert_array_equal(data.actions[3, :, 0], [a[1, 0] for a in actions_added[:3]])


def test_from_replay_buffer_discrete_with_start():
    """Padding must be a valid action: ``start`` for ``Discrete(n, start)``."""
    space = spaces.Discrete(3, start=1)
    buffer = ReplayBuffer(10, spaces.Box(-1, 1, (2,), np.float32), space, device="cpu")
    for t in range(5):
        obs = np.full((1, 2), t / 10, np.float32)
        buffer.add(obs, obs + 0.1, np.array([1 + t % 3]), np.zeros(1), np.array([t == 1]), [{}])
    data = TrajectoryDataset.from_replay_buffer(buffer)
    np.testing.assert_array_equal(data.lengths, [2, 3])
    np.testing.assert_array_equal(data.actions, [[1, 2, 1], [3, 1, 2]])
    assert data.action_space == space
