"""Shared by the buffer tests: stepped env streams, the dataset they should give, a recorder."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnvWrapper

import gym_hp_envs  # noqa: F401  (registers the HP envs)
from sb3_hiddenparam import TrajectoryDataset

ENV_ID = "HP-MountainCar-v0"
#: A transition of one env: (observation, action, next observation, done, timed out).
Transition = tuple


def env_stream(seed: int, n_steps: int, max_episode_steps: int) -> list[Transition]:
    """
    ``n_steps`` consecutive transitions of one HP-MountainCar env: even episodes start next to
    the goal and push right (they terminate), odd ones act at random and time out after
    ``max_episode_steps``.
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


def split_episodes(
    stream: list[Transition], *, rollout: bool = False, complete: bool = False
) -> list[list[Transition]]:
    """
    The pieces a buffer holding ``stream`` should give: episodes split after each done. A
    rollout buffer has no next observation for the last transition of an ended episode nor for
    the last of the stream: those are dropped. ``complete``: without the unfinished last
    episode (``stream`` starts with an episode).
    """
    pieces: list[list[Transition]] = [[]]
    for index, transition in enumerate(stream):
        last = index == len(stream) - 1
        if not (rollout and (transition[3] or last)):
            pieces[-1].append(transition)
        if transition[3]:
            pieces.append([])
    if complete:
        pieces = pieces[:-1]
    return [piece for piece in pieces if piece]


def dataset_from_pieces(
    pieces: list[list[Transition]],
    observation_space: spaces.Box,
    action_space: spaces.Space,
    horizon: int | None = None,
) -> TrajectoryDataset:
    """The TrajectoryDataset of the stepped pieces, padded as the class documents."""
    lengths = [len(piece) for piece in pieces]
    t = horizon or max(lengths)
    obs_dim = observation_space.shape[0]
    observations = np.zeros((len(pieces), t + 1, obs_dim), np.float32)
    discrete = isinstance(action_space, spaces.Discrete)
    shape = (len(pieces), t) if discrete else (len(pieces), t, action_space.shape[0])
    actions = np.full(shape, action_space.start if discrete else 0, np.float32)
    for i, piece in enumerate(pieces):
        path = [step[0] for step in piece] + [piece[-1][2]]
        observations[i, : len(path)] = path
        observations[i, len(path) :] = path[-1]
        actions[i, : len(piece)] = [step[1] for step in piece]
    return TrajectoryDataset(
        observations,
        actions.astype(np.int64) if discrete else actions,
        None,
        np.array(lengths),
        observation_space=observation_space,
        action_space=action_space,
    )


def assert_same_trajectories(
    data: TrajectoryDataset, expected: TrajectoryDataset, atol: float = 0.0
) -> None:
    """Equal lengths and actions, observations equal (or within ``atol``), padding included."""
    np.testing.assert_array_equal(data.lengths, expected.lengths)
    assert data.action_space == expected.action_space
    if atol:
        np.testing.assert_allclose(data.actions, expected.actions, atol=atol, rtol=0)
        np.testing.assert_allclose(data.observations, expected.observations, atol=atol, rtol=0)
    else:
        np.testing.assert_array_equal(data.actions, expected.actions)
        np.testing.assert_array_equal(data.observations, expected.observations)


class Recorder(VecEnvWrapper):
    """
    Records what a VecEnv did, per sub-env: every transition (the observation, the action the
    env got, the next observation, the terminal one at an episode end, done, timed out). The
    records start again at each ``reset``.
    """

    def reset(self):
        self.last = np.array(self.venv.reset())
        self.streams: list[list[Transition]] = [[] for _ in range(self.num_envs)]
        return self.last

    def step_async(self, actions: np.ndarray) -> None:
        self.actions = np.array(actions)
        self.venv.step_async(actions)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for i, stream in enumerate(self.streams):
            nxt = infos[i]["terminal_observation"] if dones[i] else obs[i]
            timeout = bool(infos[i].get("TimeLimit.truncated", False))
            stream.append((self.last[i], self.actions[i], np.array(nxt), bool(dones[i]), timeout))
        self.last = np.array(obs)
        return obs, rewards, dones, infos
