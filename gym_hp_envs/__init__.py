"""Gymnasium environments with hidden parameters (fixed within an episode, varying between)."""

from gymnasium.envs.registration import register, registry

from gym_hp_envs.adapt import WRAPPED_ID, Choice, HiddenParams, Uniform
from gym_hp_envs.adapt.standard import STANDARD_ENVS
from gym_hp_envs.core.aliases import install_module_aliases
from gym_hp_envs.core.contract import check_hidden_param_env
from gym_hp_envs.core.headless import default_mujoco_gl
from gym_hp_envs.core.observation_metadata import (
    observation_names,
    observation_periods,
    observation_units,
)
from gym_hp_envs.core.prior import HiddenParamPrior

__version__ = "0.1.0"

__all__ = [
    "ENV_IDS",
    "STANDARD_ENV_IDS",
    "Choice",
    "HiddenParamPrior",
    "HiddenParams",
    "Uniform",
    "__version__",
    "check_hidden_param_env",
    "observation_names",
    "observation_periods",
    "observation_units",
]

# Headless machines render HP-Pusher-v0 offscreen with EGL unless MUJOCO_GL says otherwise;
# set before any gym_hp_envs module imports MuJoCo.
default_mujoco_gl()

#: (id, entry point, vector entry point, max_episode_steps) of every env of the package:
#: strings, so that the env modules are imported only when an env is made.
_ENVS = (
    (
        "HP-MountainCar-v0",
        "mountain_car.mountain_car:HPMountainCarEnv",
        "mountain_car.mountain_car:HPMountainCarVectorEnv",
        200,
    ),
    ("HP-Pusher-v0", "pusher.pusher:HPPusherEnv", "pusher.pusher_vector:HPPusherVectorEnv", 100),
    ("HP-PuckPush-v0", "puck.push:HPPuckPushEnv", "puck.push:HPPuckPushVectorEnv", 100),
    ("HP-PuckTow-v0", "puck.tow:HPPuckTowEnv", "puck.tow:HPPuckTowVectorEnv", 100),
    ("HP-UAV-v0", "uav.mission:HPUAVEnv", "uav.mission:HPUAVVectorEnv", 400),
    ("HP-UAVHover-v0", "uav.hover:HPUAVHoverEnv", "uav.hover:HPUAVHoverVectorEnv", 200),
)

#: The ids of the envs this package registers.
ENV_IDS: tuple[str, ...] = tuple(env[0] for env in _ENVS)
#: The ids of Gymnasium's own envs with hidden parameters (:class:`HiddenParams`; no native
#: vector env: ``gym.make_vec`` runs them in a ``SyncVectorEnv``).
STANDARD_ENV_IDS: tuple[str, ...] = tuple(STANDARD_ENVS)

for _id, _entry_point, _vector_entry_point, _max_episode_steps in _ENVS:
    if _id not in registry:  # importing the package again must not register twice
        register(
            id=_id,
            entry_point=f"gym_hp_envs.{_entry_point}",
            vector_entry_point=f"gym_hp_envs.{_vector_entry_point}",
            max_episode_steps=_max_episode_steps,
        )
if WRAPPED_ID not in registry:  # any env: gym.make(WRAPPED_ID, env="Hopper-v5", hidden={...})
    register(id=WRAPPED_ID, entry_point="gym_hp_envs.adapt.spec:make_wrapped")
for _id, (_, _params, _max_episode_steps) in STANDARD_ENVS.items():
    if _id not in registry:
        _name = _id.removeprefix("HP-").split("-")[0]
        register(
            id=_id,
            entry_point=f"gym_hp_envs.adapt.standard:make_{_name}",
            max_episode_steps=_max_episode_steps,
        )

#: The modules of the flat layout and where they went (old -> new, under ``gym_hp_envs.``):
#: ``import gym_hp_envs.<old>`` gives the new module, with a ``DeprecationWarning``. An old
#: module whose names went to several modules maps to the package that re-exports them; the
#: families ``mountain_car``, ``pusher`` and ``uav`` kept their names (now packages).
_MOVED_MODULES = {
    "hidden_params": "core",  # core.prior and core.autoreset
    "checks": "core.checks",
    "headless": "core.headless",
    "initial_state": "core.initial_state",
    "observation_metadata": "core.observation_metadata",
    "pygame_canvas": "core.pygame_canvas",
    "assets": "pusher.assets",
    "pusher_vector": "pusher.pusher_vector",
    "battery": "uav.battery",
    "uav_dynamics": "uav.dynamics",
    "uav_hover": "uav.hover",
    "uav_params": "uav.params",
    "uav_rendering": "uav.rendering",
    "puck_push": "puck",  # puck.push, puck.params, puck.rendering
    "puck_push_physics": "puck.physics",
    "puck_tow": "puck.tow",
}
install_module_aliases(
    {f"gym_hp_envs.{old}": f"gym_hp_envs.{new}" for old, new in _MOVED_MODULES.items()}
)
