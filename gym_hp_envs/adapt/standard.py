"""Ready-made ids: Gymnasium's own envs with a hidden parameter, through :class:`HiddenParams`.

- ``HP-Pendulum-v0`` (``Pendulum-v1``): ``mass`` (``m``) and ``length`` (``l``), each uniform
  in [0.5, 1.5];
- ``HP-CartPole-v0`` (``CartPole-v1``): ``pole_length`` (the half-length ``length``), uniform
  in [0.25, 1.0];
- ``HP-Hopper-v0`` (``Hopper-v5``): ``torso_mass``, 0.5 to 2 times the torso's mass;
- ``HP-HalfCheetah-v0`` (``HalfCheetah-v5``): ``floor_friction``, 0.5 to 2 times the floor's
  friction.

Each takes the env's own kwargs (``render_mode`` included) and ``hidden_param_values`` /
``hidden_param_range``, as the package's envs do; ``gym.make_vec`` runs them in a
``SyncVectorEnv`` (``vectorization_mode="async"`` for processes).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym

from gym_hp_envs.adapt.params import HiddenParam, Uniform
from gym_hp_envs.adapt.wrapper import HiddenParams

__all__ = ["STANDARD_ENVS", "make_standard"]

#: ``id -> (the env's class path, its hidden parameters, max_episode_steps)``.
STANDARD_ENVS: dict[str, tuple[str, dict[str, HiddenParam], int]] = {
    "HP-Pendulum-v0": (
        "gymnasium.envs.classic_control.pendulum:PendulumEnv",
        {"mass": Uniform(0.5, 1.5, target="m"), "length": Uniform(0.5, 1.5, target="l")},
        200,
    ),
    "HP-CartPole-v0": (
        "gymnasium.envs.classic_control.cartpole:CartPoleEnv",
        {"pole_length": Uniform(0.25, 1.0, target="length")},
        500,
    ),
    "HP-Hopper-v0": (
        "gymnasium.envs.mujoco.hopper_v5:HopperEnv",
        {"torso_mass": Uniform(0.5, 2.0, target="body_mass:torso", scale=True)},
        1000,
    ),
    "HP-HalfCheetah-v0": (
        "gymnasium.envs.mujoco.half_cheetah_v5:HalfCheetahEnv",
        {"floor_friction": Uniform(0.5, 2.0, target="geom_friction:floor", scale=True)},
        1000,
    ),
}


def make_standard(
    env_id: str,
    hidden_param_values: Mapping[str, Sequence[float]] | None = None,
    hidden_param_range: Mapping[str, tuple[float, float]] | None = None,
    **kwargs: Any,
) -> HiddenParams:
    """The env of ``env_id`` (a key of :data:`STANDARD_ENVS`) wrapped in :class:`HiddenParams`.

    :param env_id: the id
    :param hidden_param_values: discrete sets that replace the default priors, by name
    :param hidden_param_range: ``(low, high)`` ranges that replace them, by name
    :param kwargs: the env's own constructor kwargs (e.g. ``render_mode``)
    """
    from gymnasium.envs.registration import load_env_creator

    path, params, _ = STANDARD_ENVS[env_id]
    env = load_env_creator(path)(**kwargs)
    if not isinstance(env, gym.Env):
        raise TypeError(f"{path} made a {type(env).__name__}, not a gymnasium.Env")
    return HiddenParams(
        env, params, hidden_param_values=hidden_param_values, hidden_param_range=hidden_param_range
    )


def _factory(env_id: str) -> Any:
    def make(**kwargs: Any) -> HiddenParams:
        return make_standard(env_id, **kwargs)

    path, params, steps = STANDARD_ENVS[env_id]
    module, _, cls = path.partition(":")
    lines = [
        f"Gymnasium's `{cls}` (`{module}`) with hidden parameters, through",
        "`gym_hp_envs.HiddenParams`: its spaces, rewards and episodes are the env's own",
        f"(at most {steps} steps).",
        "",
        "## Hidden parameters",
        "",
    ]
    for name, param in params.items():
        prior = (
            f"uniform in [{param.low}, {param.high}]"
            if isinstance(param, Uniform)
            else f"in {list(param.values)}"  # type: ignore[attr-defined]
        )
        how = "times the original" if param.scale else "the value of"
        lines.append(f"- `{name}`: {prior}, {how} `{param.target}`")
    lines += [
        "",
        "`hidden_param_values` and `hidden_param_range` replace the priors, by name; the",
        "env's own keyword arguments (e.g. `render_mode`) pass through.",
    ]
    make.__name__ = make.__qualname__ = "make_" + env_id.removeprefix("HP-").split("-")[0]
    make.__doc__ = "\n".join(lines)
    return make


make_Pendulum = _factory("HP-Pendulum-v0")
make_CartPole = _factory("HP-CartPole-v0")
make_Hopper = _factory("HP-Hopper-v0")
make_HalfCheetah = _factory("HP-HalfCheetah-v0")
