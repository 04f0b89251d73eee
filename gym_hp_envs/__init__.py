"""Gymnasium environments with hidden parameters (fixed within an episode, varying between)."""

from gymnasium.envs.registration import register, registry

from gym_hp_envs.headless import default_mujoco_gl
from gym_hp_envs.hidden_params import HiddenParamPrior
from gym_hp_envs.observation_metadata import (
    observation_names,
    observation_periods,
    observation_units,
)

__version__ = "0.1.0"

__all__ = [
    "ENV_IDS",
    "HiddenParamPrior",
    "__version__",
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
        "mountain_car:HPMountainCarEnv",
        "mountain_car:HPMountainCarVectorEnv",
        200,
    ),
    ("HP-Pusher-v0", "pusher:HPPusherEnv", "pusher_vector:HPPusherVectorEnv", 100),
    ("HP-PuckPush-v0", "puck_push:HPPuckPushEnv", "puck_push:HPPuckPushVectorEnv", 100),
    ("HP-PuckTow-v0", "puck_tow:HPPuckTowEnv", "puck_tow:HPPuckTowVectorEnv", 100),
    ("HP-UAV-v0", "uav:HPUAVEnv", "uav:HPUAVVectorEnv", 400),
    ("HP-UAVHover-v0", "uav_hover:HPUAVHoverEnv", "uav_hover:HPUAVHoverVectorEnv", 200),
)

#: The ids of the envs this package registers.
ENV_IDS: tuple[str, ...] = tuple(env[0] for env in _ENVS)

for _id, _entry_point, _vector_entry_point, _max_episode_steps in _ENVS:
    if _id not in registry:  # importing the package again must not register twice
        register(
            id=_id,
            entry_point=f"gym_hp_envs.{_entry_point}",
            vector_entry_point=f"gym_hp_envs.{_vector_entry_point}",
            max_episode_steps=_max_episode_steps,
        )
