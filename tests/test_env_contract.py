"""The contract every ``gym_hp_envs`` environment keeps, tested on every registered env id.

The env ids come from ``gymnasium.registry`` (``env_helpers.ENV_IDS``), so an env is tested
here the day it is registered; its kwargs variants are the prior variants (the default prior,
a discrete set, a range) plus the env-specific ones of ``env_helpers.EXTRA_KWARGS``.
Physics and other env-specific behaviour are tested in each env's own file; rendering in
``test_rendering.py``; the seeds x envs reliability figures in ``test_env_reliability.py``.
"""

import pickle

import gymnasium as gym
import numpy as np
import pytest
from env_helpers import (
    ENV_IDS,
    actions,
    default_prior,
    fixed_value,
    gym_check_env,
    rollout,
    run_python,
    sb3_check_env,
    variant_cases,
)
from gymnasium.envs.registration import load_env_creator
from gymnasium.error import ResetNeeded
from gymnasium.vector import AutoresetMode, VectorEnv

from gym_hp_envs import HiddenParamPrior

VARIANTS = variant_cases()


def variant_id(case):
    return repr(case) if not isinstance(case, str) else case


def env_class(env_id):
    return load_env_creator(gym.spec(env_id).entry_point)


def vector_class(env_id):
    return load_env_creator(gym.spec(env_id).vector_entry_point)


def first_param(env_id, **kwargs):
    """``(prior, name, low, high)`` of the env's first hidden parameter."""
    prior = default_prior(env_id, **kwargs)
    name = prior.names[0]
    return (prior, name, *prior.bounds(name))


def hidden_array(infos, name):
    """The hidden parameter ``name`` of a vector env's infos, stacked ``(steps, num_envs)``."""
    return np.stack([info["hidden_params"][name] for info in infos])


def test_envs_are_discovered():
    assert {"HP-MountainCar-v0", "HP-Pusher-v0", "HP-UAV-v0"} <= set(ENV_IDS)


# ---------------------------------------------------------------- checkers and registration
@pytest.mark.parametrize(("env_id", "kwargs"), VARIANTS, ids=variant_id)
def test_gymnasium_check_env_with_render_check(env_id, kwargs):
    gym_check_env(env_id, **kwargs)


@pytest.mark.parametrize(("env_id", "kwargs"), VARIANTS, ids=variant_id)
def test_sb3_check_env(env_id, kwargs):
    sb3_check_env(env_id, **kwargs)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_registration(env_id):
    spec = gym.spec(env_id)
    assert spec.max_episode_steps is not None and spec.max_episode_steps > 0
    assert issubclass(vector_class(env_id), VectorEnv)
    metadata = vector_class(env_id).metadata
    assert metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert metadata["render_modes"] == ["rgb_array"]
    single = env_class(env_id).metadata
    assert {"human", "rgb_array"} <= set(single["render_modes"])
    env = gym.make(env_id)
    assert env.metadata["render_fps"] > 0
    assert isinstance(env.unwrapped.hidden_param_prior, HiddenParamPrior)
    assert set(env.unwrapped.hidden_param_prior.names) <= set(env.unwrapped.param_prior.names)


def test_make_with_module_prefix_needs_no_import():
    result = run_python(
        "import sys, importlib, gymnasium as gym\n"
        "assert 'gym_hp_envs' not in sys.modules\n"
        f"for env_id in {ENV_IDS!r}:\n"
        "    env = gym.make('gym_hp_envs:' + env_id)\n"
        "    obs, info = env.reset(seed=0)\n"
        "    assert set(info['hidden_params']) == set(env.unwrapped.hidden_param_prior.names)\n"
        "    env.close()\n"
        "importlib.reload(sys.modules['gym_hp_envs'])  # no 'Overriding environment' warning\n"
    )
    assert result.returncode == 0, result.stderr


def test_import_registers_without_loading_the_env_modules():
    result = run_python(
        "import sys, gymnasium as gym, gym_hp_envs\n"
        f"assert all(env_id in gym.registry for env_id in {ENV_IDS!r})\n"
        "shared = ('gym_hp_envs.core', 'gym_hp_envs.adapt')  # the contract, no env module\n"
        "loaded = [m for m in sys.modules\n"
        "          if m.startswith('gym_hp_envs.') and not m.startswith(shared)]\n"
        "assert not loaded, loaded\n"
        "assert 'mujoco' not in sys.modules and 'pygame' not in sys.modules\n"
    )
    assert result.returncode == 0, result.stderr


# ---------------------------------------------------------------- the hidden-parameter contract
@pytest.mark.parametrize(("env_id", "kwargs"), VARIANTS, ids=variant_id)
def test_info_contract_on_reset_and_every_step(env_id, kwargs):
    env = gym.make(env_id, max_episode_steps=15, **kwargs)
    prior = env.unwrapped.hidden_param_prior
    obs, info = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    values = info["hidden_params"]
    assert list(values) == list(prior.names)
    for name, value in values.items():
        assert type(value) is float
        low, high = prior.bounds(name)
        assert low <= value <= high
        if prior.kind(name) == "discrete":
            assert value in prior.values(name)
    assert env.unwrapped.hidden_params == values
    for t, action in enumerate(actions(env.action_space, 40, seed=0)):
        obs, reward, terminated, truncated, info = env.step(action)
        assert info["hidden_params"] == values, t
        assert all(type(v) is float for v in info["hidden_params"].values())
        assert isinstance(reward, float) and env.observation_space.contains(obs)
        if terminated or truncated:
            break
    assert truncated or terminated  # the TimeLimit of 15 steps, or an earlier end
    info["hidden_params"][prior.names[0]] = 99.0  # a copy: the env is not affected
    assert env.unwrapped.hidden_params == values
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_reset_option_fixes_the_value_for_one_episode(env_id):
    prior, name, low, _ = first_param(env_id)
    value = fixed_value(prior, name)
    env = gym.make(env_id, hidden_param_values={name: [low]})
    _, info = env.reset(seed=0, options={"hidden_params": {name: value}})
    assert info["hidden_params"][name] == value
    assert env.step(env.action_space.sample())[4]["hidden_params"][name] == value
    assert env.reset()[1]["hidden_params"][name] == low  # the next episode draws again
    assert env.reset(options={"hidden_params": {}})[1]["hidden_params"][name] == low
    assert env.reset(options={"other": 1})[1]["hidden_params"][name] == low
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_reset_option_does_not_change_the_start_state(env_id):
    prior, name, _, _ = first_param(env_id)
    env = gym.make(env_id)
    obs_a, _ = env.reset(seed=5)
    obs_b, _ = env.reset(seed=5, options={"hidden_params": {name: fixed_value(prior, name)}})
    np.testing.assert_array_equal(obs_a, obs_b)
    env.close()


def bad_option_cases():
    cases = []
    for env_id in ENV_IDS:
        name = default_prior(env_id).names[0]
        for options, match in [
            ([("hidden_params", {})], "options must be a dict or None"),
            ({"hidden_params": 0.9}, r"options\['hidden_params'\] must be a dict"),
            ({"hidden_params": {"no_such_param": 1.0}}, r"'no_such_param'.*known"),
            ({"hidden_params": {name: np.nan}}, rf"\['{name}'\].*finite"),
            ({"hidden_params": {name: "1"}}, rf"\['{name}'\].*real number"),
        ]:
            cases.append((env_id, options, match))
    return cases


@pytest.mark.parametrize(("env_id", "options", "match"), bad_option_cases())
def test_bad_reset_options(env_id, options, match):
    env = env_class(env_id)()
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options=options)
    envs = vector_class(env_id)(num_envs=2)
    with pytest.raises(ValueError, match=match):
        envs.reset(seed=0, options=options)


def bad_kwargs_cases():
    cases = []
    for env_id in ENV_IDS:
        _, name, low, high = first_param(env_id)
        for kwargs, match in [
            ({"hidden_param_values": {"no_such_param": [1.0]}}, "hidden_param_values.*known"),
            ({"hidden_param_range": {"no_such_param": (0, 1)}}, "hidden_param_range.*known"),
            ({"hidden_param_values": {name: []}}, "at least one value"),
            ({"hidden_param_values": {name: [np.inf]}}, "finite"),
            ({"hidden_param_range": {name: (high + 1.0, low)}}, "low <= high"),
            ({"hidden_param_range": [(name, (low, high))]}, "hidden_param_range must be a dict"),
            (
                {"hidden_param_values": {name: [low]}, "hidden_param_range": {name: (low, high)}},
                "in both",
            ),
        ]:
            cases.append((env_id, kwargs, match))
    return cases


@pytest.mark.parametrize(("env_id", "kwargs", "match"), bad_kwargs_cases())
def test_bad_kwargs(env_id, kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make(env_id, **kwargs)
    with pytest.raises(ValueError, match=match):
        gym.make_vec(env_id, num_envs=2, **kwargs)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_unknown_kwargs_raise(env_id):
    with pytest.raises(TypeError, match="no_such_kwarg"):
        gym.make(env_id, no_such_kwarg=1.0)
    with pytest.raises(TypeError, match="no_such_kwarg"):
        gym.make_vec(env_id, num_envs=2, no_such_kwarg=1.0)
    with pytest.raises(TypeError, match="no_such_kwarg"):
        gym.make_vec(env_id, num_envs=2, vectorization_mode="sync", no_such_kwarg=1.0)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_bad_render_mode(env_id):
    with pytest.raises(ValueError, match=r"render_mode must be None or one of \['human'"):
        env_class(env_id)(render_mode="ascii")
    with pytest.raises(ValueError, match=r"render_mode must be None or one of \['rgb_array'\]"):
        vector_class(env_id)(render_mode="human")


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_vector_env_validates_sizes(env_id, bad):
    with pytest.raises(ValueError, match="num_envs must be a positive int"):
        vector_class(env_id)(num_envs=bad)
    with pytest.raises(ValueError, match="max_episode_steps must be a positive int"):
        vector_class(env_id)(num_envs=2, max_episode_steps=bad)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_step_before_reset_raises(env_id):
    env = env_class(env_id)()
    with pytest.raises(ResetNeeded):
        env.step(env.action_space.sample())
    envs = vector_class(env_id)(num_envs=2)
    with pytest.raises(ResetNeeded):
        envs.step(envs.action_space.sample())


# ---------------------------------------------------------------- make_vec and the vector env
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_make_vec_reaches_the_native_vector_env_with_kwargs(env_id):
    _, name, low, _ = first_param(env_id)
    envs = gym.make_vec(env_id, num_envs=4, hidden_param_values={name: [low]})
    assert isinstance(envs.unwrapped, vector_class(env_id))
    assert envs.unwrapped.max_episode_steps == gym.spec(env_id).max_episode_steps
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    single = gym.make(env_id)
    assert envs.single_observation_space == single.observation_space
    assert envs.single_action_space == single.action_space
    assert envs.unwrapped.hidden_param_prior.values(name).tolist() == [low]
    obs, info = envs.reset(seed=0)
    assert obs.shape == (4, *single.observation_space.shape) and obs.dtype == np.float32
    assert envs.observation_space.contains(obs)
    for _ in range(2):
        values = info["hidden_params"][name]
        assert values.dtype == np.float64
        np.testing.assert_array_equal(values, np.full(4, low))
        assert list(info["hidden_params"]) == list(single.unwrapped.hidden_param_prior.names)
        obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
        assert reward.shape == terminated.shape == truncated.shape == (4,)
    envs.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_make_vec_sync_mode_with_kwargs(env_id):
    _, name, low, high = first_param(env_id)
    envs = gym.make_vec(
        env_id, num_envs=3, vectorization_mode="sync", hidden_param_range={name: (low, high)}
    )
    assert isinstance(envs, gym.vector.SyncVectorEnv)
    _, info = envs.reset(seed=0)
    values = info["hidden_params"][name]
    assert values.shape == (3,) and np.all((values >= low) & (values <= high))
    *_, info = envs.step(envs.action_space.sample())
    np.testing.assert_array_equal(info["hidden_params"][name], values)
    envs.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_vector_env_draws_per_sub_env(env_id):
    _, name, low, high = first_param(env_id)
    envs = vector_class(env_id)(num_envs=16, hidden_param_range={name: (low, high)})
    _, info = envs.reset(seed=0)
    values = info["hidden_params"][name]
    assert values.shape == (16,) and np.unique(values).size == 16
    assert np.all((values >= low) & (values <= high))
    np.testing.assert_array_equal(envs.hidden_params[name], values)
    np.testing.assert_array_equal(envs.reset(seed=0)[1]["hidden_params"][name], values)
    values = values.copy()
    info["hidden_params"][name][:] = -1.0  # a copy: the env is not affected
    np.testing.assert_array_equal(envs.hidden_params[name], values)

    envs = vector_class(env_id)(num_envs=32, hidden_param_values={name: [low, high]})
    _, info = envs.reset(seed=0)
    assert set(info["hidden_params"][name]) == {low, high}


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_vector_reset_option_scalar_and_array(env_id):
    prior, name, low, high = first_param(env_id)
    envs = vector_class(env_id)(num_envs=3, max_episode_steps=2)
    value = fixed_value(prior, name)
    _, info = envs.reset(seed=0, options={"hidden_params": {name: value}})
    np.testing.assert_array_equal(info["hidden_params"][name], np.full(3, value))
    given = np.array([low, value, high])
    _, info = envs.reset(seed=0, options={"hidden_params": {name: given}})
    np.testing.assert_array_equal(info["hidden_params"][name], given)
    action = envs.action_space.sample()
    for _ in range(2):  # the values hold for these episodes
        *_, info = envs.step(action)
        np.testing.assert_array_equal(info["hidden_params"][name], given)
    *_, info = envs.step(action)  # the autoreset step: drawn from the prior again
    drawn = info["hidden_params"][name]
    assert np.all((drawn >= low) & (drawn <= high)) and value not in drawn
    with pytest.raises(ValueError, match=r"shape \(3,\).*got shape \(2,\)"):
        envs.reset(options={"hidden_params": {name: np.ones(2)}})


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_vector_autoreset_draws_a_new_value(env_id):
    _, name, low, high = first_param(env_id)
    envs = vector_class(env_id)(
        num_envs=4, max_episode_steps=3, hidden_param_range={name: (low, high)}
    )
    _, info = envs.reset(seed=0)
    first = info["hidden_params"][name]
    action = actions(envs.action_space, 1, seed=0)[0]
    for t in range(3):
        _, reward, terminated, truncated, info = envs.step(action)
        np.testing.assert_array_equal(info["hidden_params"][name], first)
        assert not terminated.any() and truncated.all() == (t == 2)
    obs, reward, terminated, truncated, info = envs.step(action)  # the autoreset step
    second = info["hidden_params"][name]
    assert np.all(second != first) and np.all((second >= low) & (second <= high))
    np.testing.assert_array_equal(reward, np.zeros(4))
    assert not terminated.any() and not truncated.any()
    assert envs.steps.tolist() == [0, 0, 0, 0] and not envs.prev_done.any()
    assert envs.observation_space.contains(obs)
    *_, info = envs.step(action)
    np.testing.assert_array_equal(info["hidden_params"][name], second)
    assert envs.steps.tolist() == [1, 1, 1, 1]


# ---------------------------------------------------------------- determinism and pickling
@pytest.mark.parametrize(("env_id", "kwargs"), VARIANTS, ids=variant_id)
def test_seeded_rollouts_are_bit_identical(env_id, kwargs):
    steps = actions(gym.make(env_id).action_space, 60, seed=0)
    runs = [rollout(gym.make(env_id, max_episode_steps=25, **kwargs), 42, steps) for _ in "ab"]
    assert runs[0][0].tobytes() == runs[1][0].tobytes()
    assert runs[0][1] == runs[1][1]
    other, _ = rollout(gym.make(env_id, max_episode_steps=25, **kwargs), 43, steps)
    assert other.tobytes() != runs[0][0].tobytes()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_vector_seeded_rollouts_are_bit_identical(env_id):
    _, name, low, high = first_param(env_id)
    runs = []
    for _ in range(2):
        envs = gym.make_vec(
            env_id, num_envs=4, max_episode_steps=6, hidden_param_range={name: (low, high)}
        )
        obs, infos = rollout(envs, 7, actions(envs.action_space, 15, seed=0))
        runs.append((obs.tobytes(), hidden_array(infos, name).tobytes()))
        envs.close()
    assert runs[0] == runs[1]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_pickle_continues_identically(env_id):
    _, name, low, high = first_param(env_id)
    env = gym.make(env_id, max_episode_steps=12, hidden_param_range={name: (low, high)})
    env.reset(seed=3)
    for action in actions(env.action_space, 5, seed=5):
        env.step(action)
    clone = pickle.loads(pickle.dumps(env))
    steps = actions(env.action_space, 30, seed=1)  # through the end of the episode
    a, infos_a = rollout(env, None, steps)
    b, infos_b = rollout(clone, None, steps)
    assert a.tobytes() == b.tobytes() and infos_a == infos_b

    fresh = pickle.loads(pickle.dumps(env_class(env_id)()))  # never reset: like a new env
    np.testing.assert_array_equal(fresh.reset(seed=0)[0], env_class(env_id)().reset(seed=0)[0])

    envs = vector_class(env_id)(num_envs=3, max_episode_steps=6)
    envs.reset(seed=0)
    envs.step(envs.action_space.sample())
    clone = pickle.loads(pickle.dumps(envs))
    for action in actions(envs.action_space, 15, seed=2):  # across autoresets
        out_a, out_b = envs.step(action), clone.step(action)
        for x, y in zip(out_a[:4], out_b[:4], strict=True):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(
            out_a[4]["hidden_params"][name], out_b[4]["hidden_params"][name]
        )


# ---------------------------------------------------------------- the initial_state reset option
def recorded_start(env_id, seed=11, steps=8):
    """An observation from inside a seeded episode, its hidden values and following actions."""
    env = gym.make(env_id)
    obs, info = env.reset(seed=seed)
    for action in actions(env.action_space, 3, seed=seed):
        obs, *_ = env.step(action)
    env.close()
    return obs, dict(info["hidden_params"]), actions(env.action_space, steps, seed=seed + 1)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_initial_state_option_starts_there_and_repeats(env_id):
    start, hidden, steps = recorded_start(env_id)
    options = {"initial_state": start, "hidden_params": hidden}
    runs = []
    for seed in (0, 1):  # the seed draws what the option replaces: no effect on the rollout
        env = gym.make(env_id)
        observations, infos = rollout(env, seed, steps, options=options)
        np.testing.assert_allclose(observations[0], start, rtol=1e-6, atol=1e-6)
        assert infos[0]["hidden_params"] == hidden
        runs.append(observations.tobytes())
        env.close()
    assert runs[0] == runs[1]
    # a vector env: per sub-env starts, and one start broadcast to every sub-env
    envs = vector_class(env_id)(num_envs=2)
    obs, _ = envs.reset(seed=0, options={"initial_state": np.stack([start, start])})
    np.testing.assert_allclose(obs, np.stack([start, start]), rtol=1e-6, atol=1e-6)
    obs, _ = envs.reset(seed=0, options=options)
    np.testing.assert_allclose(obs, np.stack([start, start]), rtol=1e-6, atol=1e-6)
    for _ in range(len(steps)):
        first, *_ = envs.step(np.stack([steps[0], steps[0]]))
        np.testing.assert_array_equal(first[0], first[1])
    envs.close()


def bad_initial_state_cases():
    cases = []
    for env_id in ENV_IDS:
        obs_dim = gym.make(env_id).observation_space.shape[0]
        for value, match in [
            (np.zeros(obs_dim + 1), rf"options\['initial_state'\].*\({obs_dim},\).*got shape"),
            (np.full(obs_dim, np.nan), r"options\['initial_state'\] must hold finite"),
            (["a"] * obs_dim, r"options\['initial_state'\] must hold real numbers"),
            (np.full(obs_dim, 1e6), r"options\['initial_state'\]\[0\].*outside"),
        ]:
            cases.append((env_id, value, match))
    return cases


@pytest.mark.parametrize(("env_id", "value", "match"), bad_initial_state_cases())
def test_bad_initial_state(env_id, value, match):
    env = env_class(env_id)()
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options={"initial_state": value})
    envs = vector_class(env_id)(num_envs=2)
    with pytest.raises(ValueError, match=r"options\['initial_state'\]"):
        envs.reset(seed=0, options={"initial_state": value})


def test_initial_state_env_specific_checks():
    env = env_class("HP-Pusher-v0")()
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match=r"cosine and sine.*entries 0 and 2"):
        env.reset(options={"initial_state": np.where(np.arange(12) == 0, 0.1, obs)})
    env = env_class("HP-UAV-v0")()
    obs, _ = env.reset(seed=0)
    clash = {"initial_state": obs, "hidden_params": {"ambient_temperature": float(obs[13]) + 1}}
    with pytest.raises(ValueError, match=r"disagrees with options\['initial_state'\]\[13\]"):
        env.reset(options=clash)
    same = {"initial_state": obs, "hidden_params": {"ambient_temperature": float(obs[13])}}
    np.testing.assert_array_equal(env.reset(options=same)[0], obs)
