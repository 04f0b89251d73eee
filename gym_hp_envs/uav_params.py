"""The two parameters of the UAV envs (payload mass, ambient temperature): names, default
priors, and the checks of the constructor kwargs and reset overrides against the model's
physical limits (``gym_hp_envs.uav_dynamics.PHYSICAL_LIMITS``)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from gym_hp_envs.hidden_params import HiddenParamPrior
from gym_hp_envs.uav_dynamics import PARAM_LABELS, PHYSICAL_LIMITS

__all__ = [
    "DEFAULT_HIDDEN_PARAM_RANGES",
    "PARAM_NAMES",
    "build_priors",
    "check_hidden",
    "check_override_limits",
]

#: The two parameters; ``hidden=`` picks which one is hidden, the other is observed.
PARAM_NAMES: tuple[str, str] = ("payload_mass", "ambient_temperature")
#: The default priors: continuous uniform ranges (kg, degC), drawn at every reset.
DEFAULT_HIDDEN_PARAM_RANGES: dict[str, tuple[float, float]] = {
    "payload_mass": (0.0, 0.5),
    "ambient_temperature": (-20.0, 20.0),
}


def check_hidden(hidden: Any) -> tuple[str, str]:
    """Return ``(hidden, visible)`` parameter names or raise a ``ValueError``."""
    if not isinstance(hidden, str) or hidden not in PARAM_NAMES:
        raise ValueError(f"hidden must be one of {list(PARAM_NAMES)}, got {hidden!r}")
    return hidden, PARAM_NAMES[1 - PARAM_NAMES.index(hidden)]


def _check_limits(name: str, field: str, low: float, high: float) -> None:
    """Raise a ``ValueError`` if ``[low, high]`` leaves the physical limits of ``name``."""
    lo, hi = PHYSICAL_LIMITS[name]
    if low < lo or high > hi:
        unit = PARAM_LABELS[name][1]
        raise ValueError(
            f"{field} must lie within the model's limits [{lo}, {hi}] {unit} for {name!r}, "
            f"got values in [{low}, {high}]"
        )


def build_priors(
    hidden: Any,
    hidden_param_values: Any,
    hidden_param_range: Any,
    default_ranges: Mapping[str, tuple[float, float]] = DEFAULT_HIDDEN_PARAM_RANGES,
) -> tuple[str, str, HiddenParamPrior, HiddenParamPrior, HiddenParamPrior]:
    """Validate the constructor kwargs.

    :return: ``(hidden_name, visible_name, full prior, hidden prior, visible prior)``; the full
        prior holds both parameters (draw order: payload mass, then temperature).
    """
    hidden_name, visible_name = check_hidden(hidden)
    values = {} if hidden_param_values is None else hidden_param_values
    ranges = {} if hidden_param_range is None else hidden_param_range
    if isinstance(values, Mapping) and isinstance(ranges, Mapping):
        # the defaults are ranges, which HiddenParamPrior.from_kwargs cannot take as defaults
        defaults = {
            name: bounds
            for name, bounds in default_ranges.items()
            if name not in values and name not in ranges
        }
        ranges = {**defaults, **ranges}
    placeholder = {name: [bounds[0]] for name, bounds in default_ranges.items()}
    full = HiddenParamPrior.from_kwargs(placeholder, values, ranges)
    for name in PARAM_NAMES:
        kind = "hidden_param_values" if full.kind(name) == "discrete" else "hidden_param_range"
        _check_limits(name, f"{kind}[{name!r}]", *full.bounds(name))
    spec = full.to_dict()
    hidden_prior = HiddenParamPrior.from_dict({hidden_name: spec[hidden_name]})
    visible_prior = HiddenParamPrior.from_dict({visible_name: spec[visible_name]})
    return hidden_name, visible_name, full, hidden_prior, visible_prior


def check_override_limits(override: Mapping[str, Any]) -> None:
    """Raise a ``ValueError`` if a reset override leaves the physical limits."""
    for name, value in override.items():
        array = np.asarray(value)
        _check_limits(
            name, f"options['hidden_params'][{name!r}]", float(array.min()), float(array.max())
        )
