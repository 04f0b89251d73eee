"""Hidden parameters written as text or JSON, for the command line and the run's settings.

``"torso_mass=uniform(0.5, 2, scale)"`` is ``{"torso_mass": Uniform(0.5, 2.0, scale=True,
target=...)}``; ``"m=choice(0.5, 1, 2)@m"`` names the target after ``@``. Without one, the
target follows from the name where the env says it: on a MuJoCo env ``<body>_mass``,
``<geom>_friction``, ``<joint>_damping``, ``<actuator>_gear`` and ``gravity``; on any other env
the name is the attribute. :func:`make_wrapped` (the id ``HP-Wrapped-v0``) builds a wrapped env
from JSON-able kwargs, so that a run's ``config.json`` makes it again.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym

from gym_hp_envs.adapt.params import Choice, HiddenParam, Uniform
from gym_hp_envs.adapt.targets import MUJOCO_FIELDS
from gym_hp_envs.adapt.wrapper import HiddenParams

__all__ = ["WRAPPED_ID", "make_wrapped", "param_from_dict", "param_to_dict", "parse_hidden"]

#: The id that wraps any env (``gym.make(WRAPPED_ID, env="Hopper-v5", hidden={...})``).
WRAPPED_ID = "HP-Wrapped-v0"
_SPEC = re.compile(
    r"^\s*(?P<name>[A-Za-z_][\w]*)\s*=\s*(?P<kind>uniform|choice)\s*\((?P<args>[^)]*)\)"
    r"\s*(?:@\s*(?P<target>\S+))?\s*$"
)
EXAMPLE = "torso_mass=uniform(0.5, 2, scale) or m=choice(0.5, 1, 2)@m"


def parse_hidden(text: str) -> tuple[str, dict[str, Any]]:
    """One ``--hidden`` item as ``(name, its JSON description)`` (:func:`param_from_dict`).

    :raises ValueError: naming the item and the expected form
    """
    match = _SPEC.match(text) if isinstance(text, str) else None
    if match is None:
        raise ValueError(f"--hidden {text!r} must look like {EXAMPLE}")
    words = [w.strip() for w in match["args"].split(",") if w.strip()]
    scale = "scale" in words
    try:
        numbers = [float(w) for w in words if w != "scale"]
    except ValueError:
        raise ValueError(
            f"--hidden {text!r}: the arguments must be numbers (and 'scale'), e.g. {EXAMPLE}"
        ) from None
    kind = match["kind"]
    if kind == "uniform" and len(numbers) != 2:
        raise ValueError(f"--hidden {text!r}: uniform takes two numbers, low and high")
    if kind == "choice" and not numbers:
        raise ValueError(f"--hidden {text!r}: choice takes at least one number")
    spec: dict[str, Any] = {"kind": kind, "scale": scale, "target": match["target"]}
    if kind == "uniform":
        spec.update(low=numbers[0], high=numbers[1])
    else:
        spec["values"] = numbers
    return match["name"], spec


def param_from_dict(spec: Mapping[str, Any]) -> HiddenParam:
    """The parameter of a JSON description (``kind``, ``low``/``high`` or ``values``,
    ``target``, ``scale``)."""
    target, scale = spec.get("target"), bool(spec.get("scale", False))
    if spec.get("kind") == "uniform":
        return Uniform(float(spec["low"]), float(spec["high"]), target=target, scale=scale)
    if spec.get("kind") == "choice":
        return Choice(tuple(float(v) for v in spec["values"]), target=target, scale=scale)
    raise ValueError(f"a hidden parameter's kind must be 'uniform' or 'choice', got {spec!r}")


def param_to_dict(param: HiddenParam) -> dict[str, Any]:
    """The JSON description of ``param`` (:func:`param_from_dict` reads it back)."""
    out: dict[str, Any] = {"target": param.target, "scale": param.scale}
    if isinstance(param, Uniform):
        return {"kind": "uniform", "low": param.low, "high": param.high, **out}
    return {"kind": "choice", "values": [float(v) for v in param.values], **out}  # type: ignore[attr-defined]


def _default_target(env: Any, name: str) -> str:
    """The target a name stands for on ``env`` (module docstring)."""
    is_mujoco = hasattr(env, "model") and hasattr(env.model, "body_mass")
    if not is_mujoco:
        return name
    if name == "gravity":
        return "gravity"
    for field in MUJOCO_FIELDS:
        if "_" not in field:
            continue
        suffix = "_" + field.split("_")[1]  # _mass, _friction, _damping, _gear
        if name.endswith(suffix) and len(name) > len(suffix):
            return f"{field}:{name[: -len(suffix)]}"
    raise ValueError(
        f"hidden parameter {name!r}: give its target after '@' (e.g. {name}=uniform(0.5, 2, "
        "scale)@body_mass:torso), or name it <body>_mass, <geom>_friction, <joint>_damping, "
        "<actuator>_gear or gravity"
    )


def make_wrapped(
    env: str,
    hidden: Mapping[str, Mapping[str, Any]],
    hidden_param_values: Mapping[str, Sequence[float]] | None = None,
    hidden_param_range: Mapping[str, tuple[float, float]] | None = None,
    **kwargs: Any,
) -> HiddenParams:
    """``gym.make(env, **kwargs)`` wrapped in :class:`HiddenParams` with the parameters
    ``hidden`` (name -> JSON description, :func:`param_from_dict`).

    :param env: the env id to wrap
    :param hidden: the hidden parameters
    :param hidden_param_values: discrete sets that replace their priors, by name
    :param hidden_param_range: ranges that replace them, by name
    :param kwargs: the env's own kwargs
    """
    if not isinstance(hidden, Mapping) or not hidden:
        raise ValueError(
            f"{WRAPPED_ID} needs hidden, a non-empty mapping name -> parameter, got {hidden!r}"
        )
    inner = gym.make(env, **kwargs)
    params = {}
    for name, spec in hidden.items():
        param = param_from_dict(spec)
        if param.target is None:
            param = dataclasses.replace(param, target=_default_target(inner.unwrapped, name))
        params[name] = param
    return HiddenParams(
        inner,
        params,
        hidden_param_values=hidden_param_values,
        hidden_param_range=hidden_param_range,
    )
