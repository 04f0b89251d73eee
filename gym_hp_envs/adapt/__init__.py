"""Hidden parameters for any Gymnasium env: the :class:`HiddenParams` wrapper, its parameters
(:class:`Uniform`, :class:`Choice`) and where they act."""

from gym_hp_envs.adapt.params import Choice, HiddenParam, Uniform, prior_of
from gym_hp_envs.adapt.spec import (
    WRAPPED_ID,
    make_wrapped,
    param_from_dict,
    param_to_dict,
    parse_hidden,
)
from gym_hp_envs.adapt.start_states import observation_names_of, start_state_setter
from gym_hp_envs.adapt.targets import MUJOCO_FIELDS, Targets
from gym_hp_envs.adapt.wrapper import HiddenParams

__all__ = [
    "MUJOCO_FIELDS",
    "WRAPPED_ID",
    "Choice",
    "HiddenParam",
    "HiddenParams",
    "Targets",
    "Uniform",
    "make_wrapped",
    "observation_names_of",
    "param_from_dict",
    "param_to_dict",
    "parse_hidden",
    "prior_of",
    "start_state_setter",
]
