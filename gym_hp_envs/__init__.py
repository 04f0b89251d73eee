"""Gymnasium environments with hidden parameters (fixed within an episode, varying between)."""

from gymnasium.envs.registration import register, registry

from gym_hp_envs.headless import default_mujoco_gl
from gym_hp_envs.hidden_params import HiddenParamPrior

__version__ = "0.1.0"

__all__ = ["HiddenParamPrior", "__version__"]

# Headless machines render HP-Pusher-v0 offscreen with EGL unless MUJOCO_GL says otherwise;
# set before any gym_hp_envs module imports MuJoCo.
default_mujoco_gl()

# String entry points: the env modules are imported only when an env is made.
if "HP-MountainCar-v0" not in registry:
    register(
        id="HP-MountainCar-v0",
        entry_point="gym_hp_envs.mountain_car:HPMountainCarEnv",
        vector_entry_point="gym_hp_envs.mountain_car:HPMountainCarVectorEnv",
        max_episode_steps=200,
    )
if "HP-Pusher-v0" not in registry:
    register(
        id="HP-Pusher-v0",
        entry_point="gym_hp_envs.pusher:HPPusherEnv",
        vector_entry_point="gym_hp_envs.pusher_vector:HPPusherVectorEnv",
        max_episode_steps=100,
    )
if "HP-UAV-v0" not in registry:
    register(
        id="HP-UAV-v0",
        entry_point="gym_hp_envs.uav:HPUAVEnv",
        vector_entry_point="gym_hp_envs.uav:HPUAVVectorEnv",
        max_episode_steps=400,
    )
