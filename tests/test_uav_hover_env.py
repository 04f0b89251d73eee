"""HP-UAVHover-v0: why knowing the payload pays (the trim and the offsets of memoryless
feedback, checked on the dynamics), and the task (reward, start, episode end, the dynamics
shared with HP-UAV-v0). The contract every env keeps is tested in ``test_env_contract.py``."""

import gymnasium as gym
import numpy as np
import pytest
from env_helpers import load_script

import gym_hp_envs  # noqa: F401
from gym_hp_envs.uav.hover import (
    MAX_EPISODE_STEPS,
    SET_POINT_ALTITUDE,
    hover_reward,
    trim_actions,
)

#: The physics checks of the docs' tables (``scripts/env_checks/uav_hover_checks.py``): its
#: ``hold`` flies the linear policies these tests check.
hover_checks = load_script("scripts/env_checks/uav_hover_checks.py")
PAYLOADS = hover_checks.PAYLOADS
hold = hover_checks.hold


def test_trim_depends_on_the_payload_and_holds_the_hover():
    trims = np.array([trim_actions(p) for p in PAYLOADS])
    # the nominal payload needs no trim; 0 and 0.5 kg need -+0.48 collective, +-0.19 pitch
    np.testing.assert_allclose(trims[2], [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(trims[[0, 4], 0], [-0.476, 0.476], atol=1e-3)
    np.testing.assert_allclose(trims[[0, 4], 1], [0.190, -0.190], atol=1e-3)
    # the trim alone (no feedback) holds every payload within 1 cm for 30 s
    assert hold(PAYLOADS, (0.0, 0.0, 0.0, 0.0), trimmed=True).max() < 0.01


def test_memoryless_feedback_holds_a_payload_dependent_offset():
    # altitude: a proportional gain kz leaves |collective trim| / kz (m), which the trim removes
    for kz in (1.0, 3.0, 10.0):
        offset = hold(PAYLOADS, (kz, 1.0, 0.0, 0.0), trimmed=False)[2]
        expected = np.abs([trim_actions(p)[0] for p in PAYLOADS]) / kz
        np.testing.assert_allclose(offset, expected, atol=2e-3)
    assert hold(PAYLOADS, (1.0, 1.0, 0.0, 0.0), trimmed=True)[2].max() < 1e-3
    # position: the pitch torque of the payload's centre of mass must be cancelled by standing
    # off; fed back from position and velocity only, the attitude loop's lag caps the stable
    # gain, so the best such policy of a grid keeps >= 0.1 m at 0 and 0.5 kg; with the trim,
    # the same gains: ~0
    scores = hover_checks.grid()  # kx 0.25-4 per m by kvx 0.5-3 per m/s, kz 10, at 0 and 0.5 kg
    best = hover_checks.best_gains(scores)
    assert scores[best][0] > 0.1, (best, scores[best])
    trimmed = hold(PAYLOADS[[0, 4]], (10.0, 1.0, *best), trimmed=True)
    assert trimmed[0].max() < 0.01
    assert hold(PAYLOADS[[2]], (10.0, 1.0, *best), trimmed=False)[0].max() < 0.01  # nominal
    # ... but attitude feedback (the policy sees roll and pitch) lifts that cap: the offset then
    # falls as |pitch trim| / kx, so a memoryless policy can shrink both offsets with its gains
    for kx in (2.0, 4.0):
        offset = hold(PAYLOADS[[0, 4]], (10.0, 1.0, kx, 1.0, 8.0), trimmed=False)[0]
        np.testing.assert_allclose(offset, 0.19 / kx, rtol=0.05)


def test_memoryless_feedback_figures_of_the_checks_script():
    # the grid's best position-and-velocity gains oscillate, the next smaller one settles
    scores = hover_checks.grid((1.0, 1.5), (0.5, 1.0))
    assert hover_checks.best_gains(scores) == (1.5, 1.0)
    assert hover_checks.oscillating_gains(scores) == (1.5, 1.0)
    # at -20 degC a heavy vehicle cannot stay up even at full collective, but falls slower
    # on a full pack (the cap sustains more thrust)
    times = [hover_checks.time_to_ground(soc=soc) for soc in (0.8, 1.0)]
    assert 5.0 < times[0] < times[1] < 20.0


def test_reward_and_set_point():
    state = np.zeros((13, 3))
    state[2] = SET_POINT_ALTITUDE + np.array([0.0, 0.5, 5.0])
    np.testing.assert_allclose(hover_reward(state, np.zeros((3, 4))), [1.0, 0.5, 1 / 11])
    # the action cost: 0.01 x the mean squared action
    np.testing.assert_allclose(hover_reward(state[:, :1], np.ones((1, 4))), [0.99])


def test_reward_length_sets_the_reward_scale():
    state = np.zeros((13, 2))
    state[2] = SET_POINT_ALTITUDE + np.array([0.1, 0.5])
    np.testing.assert_allclose(hover_reward(state, np.zeros((2, 4)), 0.1), [0.5, 1 / 6])
    actions = np.random.default_rng(0).uniform(-1, 1, (30, 4))
    rewards = {}
    for length in (0.5, 0.1):
        single = gym.make("HP-UAVHover-v0", reward_length=length)
        single.reset(seed=3)
        vector = gym.make_vec(
            "HP-UAVHover-v0", num_envs=1, vectorization_mode="vector_entry_point",
            reward_length=length,
        )  # fmt: skip
        vector.reset(seed=3)
        steps = [(single.step(a)[1], vector.step(a[None])[1][0]) for a in actions]
        np.testing.assert_allclose(*zip(*steps, strict=True))  # single and vector agree
        rewards[length] = np.array([r for r, _ in steps])
        assert single.unwrapped.reward_length == length
    # the same flight (the dynamics do not read the reward); a tighter scale pays less off it
    assert (rewards[0.1] < rewards[0.5]).all()


@pytest.mark.parametrize("bad", [0, -0.5, float("inf"), float("nan"), "1", True, None])
def test_reward_length_must_be_a_positive_distance(bad):
    for make in (
        lambda: gym.make("HP-UAVHover-v0", reward_length=bad),
        lambda: gym.make_vec(
            "HP-UAVHover-v0", num_envs=2, vectorization_mode="vector_entry_point",
            reward_length=bad,
        ),
    ):  # fmt: skip
        with pytest.raises(ValueError, match="reward_length must be a positive finite distance"):
            make()


def test_start_episode_end_and_priors():
    env = gym.make("HP-UAVHover-v0")
    assert env.spec.max_episode_steps == MAX_EPISODE_STEPS == 200
    prior = env.unwrapped.param_prior
    assert prior.bounds("payload_mass") == (0.0, 0.5)
    assert prior.bounds("ambient_temperature") == (0.0, 30.0)
    starts = []
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        starts.append(obs)
        np.testing.assert_array_equal(env.unwrapped.target, [0.0, 0.0])
    starts = np.array(starts)
    assert np.abs(starts[:, :2]).max() <= 1.0
    assert np.abs(starts[:, 2] - SET_POINT_ALTITUDE).max() <= 1.0
    assert np.abs(starts[:, 5]).max() <= 0.2 and starts[:, 12].min() >= 0.8
    # a hovering policy (the trim) is truncated after 200 steps, every reward in (0, 1]
    env.reset(seed=0, options={"hidden_params": {"payload_mass": 0.5}})
    collective, pitch = trim_actions(0.5)
    rewards, steps, terminated, truncated = [], 0, False, False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, _ = env.step(np.array([collective, 0, pitch, 0]))
        rewards.append(reward)
        steps += 1
    assert (steps, terminated, truncated) == (200, False, True)
    assert 0.0 < min(rewards) and max(rewards) <= 1.0
    # falling to the ground (zero collective, the heaviest payload) ends the episode
    env.reset(seed=0, options={"hidden_params": {"payload_mass": 0.5}})
    for steps in range(1, 200):  # noqa: B007
        obs, reward, terminated, truncated, _ = env.step(np.array([-1.0, 0, 0, 0]))
        if terminated:
            break
    assert terminated and obs[2] == 0.0 and steps < 50
    env.close()


@pytest.mark.parametrize("payload", [0.0, 0.5])
def test_dynamics_are_hp_uav_v0s(payload):
    """The same parameters, state and actions give the same trajectory as HP-UAV-v0."""
    params = {"payload_mass": payload, "ambient_temperature": 10.0}
    hover = gym.make("HP-UAVHover-v0").unwrapped
    mission = gym.make("HP-UAV-v0").unwrapped
    hover.reset(seed=1, options={"hidden_params": params})
    mission.reset(seed=1, options={"hidden_params": params})
    mission.state = hover.state
    rng = np.random.default_rng(0)
    for _ in range(50):
        action = rng.uniform(-0.3, 0.3, size=4).astype(np.float32)
        obs_h, *_ = hover.step(action)
        obs_m, *_ = mission.step(action)
        np.testing.assert_array_equal(obs_h, obs_m)


def test_both_hidden_flies_as_one_hidden_without_observation_13():
    both = gym.make("HP-UAVHover-v0", hidden=("payload_mass", "ambient_temperature"))
    one = gym.make("HP-UAVHover-v0")
    params = {"payload_mass": 0.4, "ambient_temperature": 5.0}
    obs_b, info = both.reset(seed=2, options={"hidden_params": params})
    obs_o, _ = one.reset(seed=2, options={"hidden_params": params})
    assert obs_b.shape == (13,) and info["hidden_params"] == params
    assert obs_b.tobytes() == obs_o[:13].tobytes()
    for action in np.random.default_rng(0).uniform(-0.3, 0.3, size=(50, 4)):
        obs_b, reward_b, *_ = both.step(action)
        obs_o, reward_o, *_ = one.step(action)
        assert obs_b.tobytes() == obs_o[:13].tobytes() and reward_b == reward_o
