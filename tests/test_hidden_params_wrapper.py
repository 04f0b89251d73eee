"""``gym_hp_envs.HiddenParams``: the hidden-parameter contract for any Gymnasium env, its
targets (MuJoCo model fields, env attributes, a callable), the ready-made ids, and the public
contract checker ``check_hidden_param_env`` on every registered id."""

import pickle

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from env_helpers import (
    ENV_IDS,
    IgnoresResetOptions,
    check_warnings,
    mujoco_render_error,
    recording_warnings,
)
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common import env_checker as sb3_checker

import gym_hp_envs
from gym_hp_envs import Choice, HiddenParams, Uniform, check_hidden_param_env, observation_names
from gym_hp_envs.adapt import WRAPPED_ID, param_from_dict, param_to_dict, parse_hidden

#: The ready-made ids of Gymnasium's envs, from the registry (a new one is tested here the day
#: it is registered).
STANDARD_IDS = sorted(
    spec.id
    for spec in gym.registry.values()
    if isinstance(spec.entry_point, str)
    and spec.entry_point.startswith("gym_hp_envs.adapt.standard:")
)
#: What Gymnasium's check_env says of any wrapped env, and of Pendulum's own action space.
WRAPPED_WARNINGS = (
    r"is different from the unwrapped version",
    r"symmetric and normalized space",
    r"A Box observation space (minimum|maximum) value is -?infinity",
)
#: Every MuJoCo target kind on Hopper-v5 (names as in its model).
HOPPER_PARAMS = {
    "torso_mass": Uniform(0.5, 2.0, target="body_mass:torso", scale=True),
    "foot_friction": Uniform(0.5, 2.0, target="geom_friction:foot_geom", scale=True),
    "thigh_damping": Uniform(0.5, 2.0, target="dof_damping:thigh_joint", scale=True),
    "thigh_gear": Uniform(0.5, 1.5, target="actuator_gear:thigh_joint", scale=True),
    "gravity": Uniform(-12.0, -8.0, target="gravity"),
}
MODEL_FIELDS = ("body_mass", "body_inertia", "geom_friction", "dof_damping", "actuator_gear")


def test_the_ready_made_ids_are_registered():
    assert set(STANDARD_IDS) == set(gym_hp_envs.STANDARD_ENV_IDS)
    assert {"HP-Pendulum-v0", "HP-CartPole-v0", "HP-Hopper-v0", "HP-HalfCheetah-v0"} <= set(
        STANDARD_IDS
    )


# ---------------------------------------------------------------- the checker, every id
@pytest.mark.parametrize("env_id", ENV_IDS + STANDARD_IDS)
def test_every_registered_id_keeps_the_contract(env_id):
    env = gym.make(env_id)
    check_hidden_param_env(env, n_seeds=20)
    env.close()


def test_the_checker_names_what_is_missing():
    with pytest.raises(AssertionError, match=r"has no hidden_param_prior attribute.*HiddenParams"):
        check_hidden_param_env(gym.make("Pendulum-v1"))
    ignores = IgnoresResetOptions()
    with pytest.raises(AssertionError, match="does not fix the value"):
        check_hidden_param_env(ignores)


class _SkipsTheDrawWhenFixed(HiddenParams):
    """Draws no parameter when they are given: fixing one changes the start state."""

    def reset(self, *, seed=None, options=None):
        if not options or "hidden_params" not in options:
            return super().reset(seed=seed, options=options)
        obs, info = self.env.reset(seed=seed)
        self.hidden_params = {**self.hidden_params, **options["hidden_params"]}
        return obs, {**info, "hidden_params": dict(self.hidden_params)}


class _IgnoresInitialState(HiddenParams):
    def reset(self, *, seed=None, options=None):
        options = {k: v for k, v in (options or {}).items() if k != "initial_state"}
        return super().reset(seed=seed, options=options)


def test_the_checker_catches_a_start_that_depends_on_the_override_and_an_ignored_start():
    params = {"mass": Uniform(0.5, 2.0, target="m")}
    with pytest.raises(AssertionError, match="changes the start state"):
        check_hidden_param_env(_SkipsTheDrawWhenFixed(gym.make("Pendulum-v1"), params))
    with pytest.raises(AssertionError, match="ignores the option"):
        check_hidden_param_env(_IgnoresInitialState(gym.make("Pendulum-v1"), params))


# ---------------------------------------------------------------- the ready-made ids
@pytest.mark.parametrize("env_id", STANDARD_IDS)
def test_gymnasium_and_sb3_checkers(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    if isinstance(env.unwrapped, gym.envs.mujoco.MujocoEnv) and mujoco_render_error():
        pytest.skip(mujoco_render_error())
    while not isinstance(env, HiddenParams):  # the env the id gives, under make's wrappers
        env = env.env
    env.metadata = {**env.metadata, "render_modes": ["rgb_array"]}  # "human": test_human_render
    with recording_warnings() as records:
        check_env(env)
    env.close()
    check_warnings(records, WRAPPED_WARNINGS)
    with recording_warnings() as records:
        sb3_checker.check_env(gym.make(env_id))
    check_warnings(records, (r"symmetric and normalized Box action space",))


@pytest.mark.parametrize("env_id", STANDARD_IDS)
def test_priors_as_kwargs_and_seeded_rollouts(env_id):
    env = gym.make(env_id)
    prior = env.get_wrapper_attr("hidden_param_prior")
    name = prior.names[0]
    low, high = prior.bounds(name)
    fixed = gym.make(env_id, hidden_param_values={name: [low]})
    assert fixed.reset(seed=3)[1]["hidden_params"][name] == low
    ranged = gym.make(env_id, hidden_param_range={name: (low, (low + high) / 2)})
    values = [ranged.reset(seed=s)[1]["hidden_params"][name] for s in range(20)]
    assert low <= min(values) < max(values) <= (low + high) / 2
    with pytest.raises(ValueError, match="unknown hidden parameter"):
        gym.make(env_id, hidden_param_values={"nope": [1.0]})
    runs = []
    for _ in range(2):
        obs, _ = env.reset(seed=7)
        env.action_space.seed(7)
        steps = [obs]
        for _ in range(20):
            obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
            steps.append(obs)
            if terminated or truncated:
                break
        runs.append(np.stack(steps))
    np.testing.assert_array_equal(*runs)
    frame = gym.make(env_id, render_mode="rgb_array")
    if isinstance(frame.unwrapped, gym.envs.mujoco.MujocoEnv) and mujoco_render_error():
        return
    frame.reset(seed=0)
    image = frame.render()
    assert image.ndim == 3 and image.shape[2] == 3 and image.dtype == np.uint8


@pytest.mark.parametrize("env_id", STANDARD_IDS)
@pytest.mark.parametrize("mode", ["sync", "async"])
def test_vector_envs_draw_per_sub_env(env_id, mode):
    envs = gym.make_vec(env_id, num_envs=3, vectorization_mode=mode)
    _, info = envs.reset(seed=0)
    name = envs.get_attr("hidden_param_prior")[0].names[0]
    values = info["hidden_params"][name]
    assert values.shape == (3,) and len(set(values.tolist())) == 3
    *_, info = envs.step(envs.action_space.sample())
    np.testing.assert_array_equal(info["hidden_params"][name], values)
    envs.close()


# ---------------------------------------------------------------- MuJoCo targets
def test_mujoco_targets_restore_the_model_exactly_after_100_episodes():
    env = HiddenParams(gym.make("Hopper-v5"), HOPPER_PARAMS)
    model = env.unwrapped.model
    original = {f: getattr(model, f).copy() for f in MODEL_FIELDS}
    original["gravity"] = model.opt.gravity.copy()
    env.action_space.seed(0)
    for seed in range(100):
        env.reset(seed=seed)
        for _ in range(3):
            env.step(env.action_space.sample())
    assert not np.array_equal(model.body_mass, original["body_mass"])  # an episode's values
    env.close()  # writes the originals back, as every reset does first
    for name in MODEL_FIELDS:
        np.testing.assert_array_equal(getattr(model, name), original[name], err_msg=name)
    np.testing.assert_array_equal(model.opt.gravity, original["gravity"])


def test_mujoco_targets_write_what_they_say():
    env = HiddenParams(gym.make("Hopper-v5"), HOPPER_PARAMS)
    model = env.unwrapped.model
    torso = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "torso")
    mass, inertia = model.body_mass[torso], model.body_inertia[torso].copy()
    gear = model.actuator_gear[0, 0]
    fixed = {"torso_mass": 2.0, "thigh_gear": 0.5, "gravity": -9.0}
    _, info = env.reset(seed=0, options={"hidden_params": fixed})
    assert info["hidden_params"]["torso_mass"] == 2.0
    assert model.body_mass[torso] == pytest.approx(2 * mass)
    np.testing.assert_allclose(model.body_inertia[torso], 2 * inertia)  # scaled alike
    assert model.actuator_gear[0, 0] == pytest.approx(0.5 * gear)  # the thigh's actuator
    assert model.opt.gravity[2] == -9.0  # absolute, not scaled
    env.reset(seed=1, options={"hidden_params": {"torso_mass": 1.0}})
    assert model.body_mass[torso] == pytest.approx(mass)


def test_a_heavier_torso_changes_the_dynamics():
    obs = []
    for value in (0.5, 2.0):
        env = gym.make("HP-Hopper-v0")
        env.reset(seed=0, options={"hidden_params": {"torso_mass": value}})
        env.action_space.seed(0)
        obs.append([env.step(env.action_space.sample())[0] for _ in range(30)][-1])
    assert np.abs(obs[0] - obs[1]).max() > 0.05


@pytest.mark.parametrize(
    ("params", "match"),
    [
        ({"m": Uniform(0.5, 2.0, target="body_mass:tors")}, r"no body named 'tors'.*'torso'"),
        ({"f": Uniform(0.5, 2.0, target="geom_friction:x")}, r"no geom named 'x'.*'foot_geom'"),
        ({"d": Uniform(0.5, 2.0, target="dof_damping:x")}, r"no joint named 'x'.*'thigh_joint'"),
        ({"g": Uniform(0.5, 2.0, target="actuator_gear:x")}, r"no actuator.*'thigh_joint'"),
        ({"m": Uniform(0.5, 2.0, target="mass:torso")}, r"not a MuJoCo target.*body_mass"),
        ({"m": Uniform(-1.0, 2.0, target="body_mass:torso")}, r"params\['m'\].*must be positive"),
        (
            {"m": Uniform(-1.0, 2.0, target="body_mass:torso", scale=True)},
            r"times the original 3.66.*must be positive",
        ),
        ({"f": Uniform(-0.1, 1.0, target="geom_friction:floor")}, "must be non-negative"),
        ({"g": Choice([-1.0, 1.0], target="actuator_gear:thigh_joint")}, "original's sign"),
        ({"g": Uniform(-10.0, 1.0, target="gravity")}, "pointing down"),
        ({"m": 2.0}, r"params\['m'\] must be a Uniform"),
    ],
)
def test_bad_mujoco_targets_name_the_field_and_the_choices(params, match):
    with pytest.raises((ValueError, TypeError), match=match):
        HiddenParams(gym.make("Hopper-v5"), params)


def test_bad_values_in_kwargs_and_options():
    with pytest.raises(ValueError, match=r"hidden_param_range\['torso_mass'\].*positive"):
        gym.make("HP-Hopper-v0", hidden_param_range={"torso_mass": (-1.0, 1.0)})
    env = gym.make("HP-Hopper-v0")
    with pytest.raises(ValueError, match=r"options\['hidden_params'\]\['torso_mass'\]"):
        env.reset(options={"hidden_params": {"torso_mass": 0.0}})
    with pytest.raises(ValueError, match="unknown"):
        env.reset(options={"hidden_params": {"mass": 1.0}})


# ---------------------------------------------------------------- attributes and callables
def test_classic_control_attributes_and_what_they_cache():
    env = HiddenParams(gym.make("CartPole-v1"), {"pole": Uniform(0.25, 1.0, target="length")})
    env.reset(seed=0, options={"hidden_params": {"pole": 1.0}})
    cartpole = env.unwrapped
    assert cartpole.length == 1.0 and cartpole.polemass_length == pytest.approx(0.1)
    acrobot = HiddenParams(gym.make("Acrobot-v1"), {"m1": Choice([2.0], target="LINK_MASS_1")})
    acrobot.reset(seed=0)
    assert acrobot.unwrapped.LINK_MASS_1 == 2.0
    with pytest.raises(ValueError, match=r"has no attribute 'mass'.*'masspole'"):
        HiddenParams(gym.make("CartPole-v1"), {"mass": Uniform(0.1, 1.0)})
    with pytest.raises(ValueError, match=r"CartPoleEnv.length.*must be positive"):
        HiddenParams(gym.make("CartPole-v1"), {"pole": Uniform(-0.5, 1.0, target="length")})


def _set_power(env, params):
    env.power = 0.0015 * params["power"]


def test_a_callable_applies_the_parameters():
    env = HiddenParams(
        gym.make("MountainCarContinuous-v0"), {"power": Uniform(0.5, 1.5)}, apply=_set_power
    )
    _, info = env.reset(seed=0)
    assert env.unwrapped.power == pytest.approx(0.0015 * info["hidden_params"]["power"])
    assert pickle.loads(pickle.dumps(env)).reset(seed=0)[1] == env.reset(seed=0)[1]
    with pytest.raises(TypeError, match="apply must be a callable"):
        HiddenParams(gym.make("Pendulum-v1"), {"m": Uniform(0.5, 1.5)}, apply=1.0)


# ---------------------------------------------------------------- the start state
#: Envs whose observation fixes their state, each with a parameter (the value does not matter).
SETTABLE = {
    "Pendulum-v1": {"x": Choice([10.0], target="g")},
    "CartPole-v1": {"x": Choice([0.02], target="tau")},
    "Acrobot-v1": {"x": Choice([1.0], target="LINK_MASS_1")},
    "MountainCarContinuous-v0": {"x": Choice([0.0015], target="power")},
    "HalfCheetah-v5": {"x": Choice([1.0], target="body_mass:torso", scale=True)},
}


@pytest.mark.parametrize("env_id", SETTABLE)
def test_initial_state_is_honoured_where_the_observation_is_the_state(env_id):
    env = HiddenParams(gym.make(env_id), SETTABLE[env_id])
    env.reset(seed=0)
    env.action_space.seed(0)
    target = [env.step(env.action_space.sample())[0] for _ in range(5)][-1]
    obs, _ = env.reset(seed=1, options={"initial_state": target})
    np.testing.assert_allclose(obs, target, rtol=1e-6, atol=1e-6)


def test_initial_state_is_refused_where_the_observation_is_not_the_state():
    env = HiddenParams(gym.make("Ant-v5"), {"m": Uniform(0.5, 2.0, target="body_mass:torso")})
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match=r"cannot be set from an observation.*initial_state="):
        env.reset(options={"initial_state": obs})


def test_observation_names_where_known():
    assert observation_names(gym.make("HP-Pendulum-v0"))[2] == "angular velocity"
    names = observation_names(gym.make("HP-Hopper-v0"))
    assert names[:2] == ("rootz", "rooty") and names[-1] == "foot_joint velocity"
    assert len(names) == 11


@pytest.mark.parametrize(
    ("env_id", "name"),
    [("HP-MountainCar-v0", "gravity_scale"), ("HP-Pusher-v0", "torque_strength")],
)
def test_our_envs_refuse_meaningless_values_as_the_wrapper_does(env_id, name):
    for kwargs in ({"hidden_param_values": {name: [-0.5]}}, {"hidden_param_range": {name: (0, 1)}}):
        kwarg = next(iter(kwargs))
        with pytest.raises(ValueError, match=rf"{kwarg}\['{name}'\].*must be > 0"):
            gym.make(env_id, **kwargs)
        with pytest.raises(ValueError, match=rf"{kwarg}\['{name}'\].*must be > 0"):
            gym.make_vec(env_id, num_envs=2, **kwargs)
    with pytest.raises(ValueError, match=rf"options\['hidden_params'\]\['{name}'\].*> 0"):
        gym.make(env_id).reset(options={"hidden_params": {name: -0.5}})
    with pytest.raises(ValueError, match="must be > 0"):
        gym.make_vec(env_id, num_envs=2).reset(
            options={"hidden_params": {name: np.array([1.0, 0.0])}}
        )


# ---------------------------------------------------------------- any env, from text
@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (
            "torso_mass=uniform(0.5, 2, scale)",
            ("torso_mass", {"kind": "uniform", "low": 0.5, "high": 2.0, "scale": True}),
        ),
        ("m=choice(0.5, 1, 2)@m", ("m", {"kind": "choice", "values": [0.5, 1.0, 2.0]})),
    ],
)
def test_parse_hidden(text, expected):
    name, spec = parse_hidden(text)
    assert name == expected[0] and expected[1].items() <= spec.items()
    assert param_to_dict(param_from_dict(spec)) == {**spec, "target": spec["target"]}


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("torso_mass", "must look like"),
        ("m=uniform(1)", "two numbers"),
        ("m=choice()", "at least one number"),
        ("m=uniform(a, b)", "must be numbers"),
    ],
)
def test_parse_hidden_refuses_what_it_cannot_read(text, match):
    with pytest.raises(ValueError, match=match):
        parse_hidden(text)


def test_the_wrapped_id_takes_the_targets_from_the_names():
    hidden = dict(
        parse_hidden(t)
        for t in ("floor_friction=uniform(0.5, 2, scale)", "gravity=uniform(-12, -8)")
    )
    env = gym.make(WRAPPED_ID, env="HalfCheetah-v5", hidden=hidden)
    check_hidden_param_env(env)
    model = env.unwrapped.model
    env.reset(seed=0, options={"hidden_params": {"floor_friction": 2.0, "gravity": -9.0}})
    assert model.geom_friction[0, 0] == pytest.approx(0.8) and model.opt.gravity[2] == -9.0
    with pytest.raises(ValueError, match=r"give its target after '@'"):
        gym.make(WRAPPED_ID, env="Hopper-v5", hidden=dict([parse_hidden("torso=uniform(1, 2)")]))
    pendulum = gym.make(
        WRAPPED_ID, env="Pendulum-v1", hidden=dict([parse_hidden("m=uniform(1, 2)")])
    )
    assert pendulum.reset(seed=0)[1]["hidden_params"]["m"] == pendulum.unwrapped.m


def test_hp_analyze_run_wraps_the_env_it_is_given(monkeypatch, tmp_path):
    from sb3_hiddenparam.pipeline import cli, run

    seen = {}

    def stop(config, *args, **kwargs):
        seen["config"] = config
        raise SystemExit(0)

    monkeypatch.setattr(run, "run_pipeline", stop)
    with pytest.raises(SystemExit):
        args = "run --env Pendulum-v1 --quick --hidden m=uniform(0.5,2) l=choice(0.5,1)".split()
        cli.main([*args, "--out", str(tmp_path / "run")])
    config = seen["config"]
    assert config.env_id == WRAPPED_ID and config.env_kwargs["env"] == "Pendulum-v1"
    assert list(config.env_kwargs["hidden"]) == ["m", "l"]
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["run", "--env", "Pendulum-v1", "--hidden", "m=gauss(1)", "--out", str(tmp_path)])
    assert exit_info.value.code == 2


def test_the_report_says_why_the_imagined_check_is_not_drawn():
    from sb3_hiddenparam import collect_trajectories
    from sb3_hiddenparam.pipeline import default_config, sections, stages

    hidden = dict([parse_hidden("torso_mass=uniform(0.5, 2, scale)")])
    reasons = {}
    for env in ("Ant-v5", "HalfCheetah-v5"):
        kwargs = {"env": env, "hidden": hidden}
        config = default_config(WRAPPED_ID, quick=True, env_kwargs=kwargs)
        data = collect_trajectories(WRAPPED_ID, 2, 3, env_kwargs=kwargs, progress_bar=False)
        reasons[env] = stages._refuses_initial_state(config, data)
    assert reasons["Ant-v5"].startswith("the env cannot start from a recorded observation")
    assert reasons["HalfCheetah-v5"] == ""
    lines = sections._no_imagination_lines(["torso_mass"], "the env cannot start from it (x)")
    assert lines[2].startswith("Not drawn: the env cannot start from it (x)")
