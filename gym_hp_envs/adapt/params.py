"""The hidden parameters of a wrapped env: where each one acts and the prior it is drawn from.

A parameter is a :class:`Uniform` range or a :class:`Choice` of values, with the place it acts
on (``target``) and whether a drawn value replaces the original (``scale=False``) or multiplies
it (``scale=True``, so ``Uniform(0.5, 2.0, scale=True)`` halves to doubles a mass). Targets:

- a MuJoCo env (Gymnasium's ``MujocoEnv``): ``"body_mass:<body>"`` (its inertia scaled alike),
  ``"geom_friction:<geom>"`` (the sliding coefficient), ``"dof_damping:<joint>"``,
  ``"actuator_gear:<actuator>"`` or ``"gravity"`` (its z component), names as in the model;
- any other env: the name of an attribute of ``env.unwrapped`` (e.g. Pendulum's ``"m"``),
  with the quantities a classic-control env caches from it recomputed (CartPole's
  ``total_mass`` and ``polemass_length``).

With ``HiddenParams(..., apply=callable)`` the targets are not used: the callable applies the
parameters itself.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gym_hp_envs.core.prior import HiddenParamPrior

__all__ = ["Choice", "HiddenParam", "Uniform", "prior_of"]


@dataclass(frozen=True)
class HiddenParam:
    """A hidden parameter: its prior (a range or a set of values) and where it acts.

    :param target: where it acts (module docstring); ``None``: the parameter's name
    :param scale: the drawn value multiplies the original instead of replacing it
    """

    target: str | None = field(default=None, kw_only=True)
    scale: bool = field(default=False, kw_only=True)

    def prior_entry(self, name: str) -> tuple[str, Any]:
        """``("values", set)`` or ``("ranges", (low, high))`` of :class:`HiddenParamPrior`."""
        raise NotImplementedError


@dataclass(frozen=True)
class Uniform(HiddenParam):
    """A value drawn uniformly from ``[low, high]`` at every reset.

    :param low: the range's low end
    :param high: the range's high end
    """

    low: float = 0.0
    high: float = 1.0

    def prior_entry(self, name: str) -> tuple[str, Any]:
        for end in ("low", "high"):
            value = getattr(self, end)
            if not isinstance(value, int | float) or not math.isfinite(value):
                raise ValueError(f"{name}: Uniform's {end} must be a finite number, got {value!r}")
        return "ranges", (float(self.low), float(self.high))


@dataclass(frozen=True)
class Choice(HiddenParam):
    """A value drawn uniformly from a set of values at every reset.

    :param values: the values (at least one)
    """

    values: Sequence[float] = (1.0,)

    def prior_entry(self, name: str) -> tuple[str, Any]:
        return "values", [float(v) for v in np.asarray(self.values, dtype=np.float64).ravel()]


def prior_of(
    params: Mapping[str, HiddenParam],
    hidden_param_values: Mapping[str, Sequence[float]] | None = None,
    hidden_param_range: Mapping[str, tuple[float, float]] | None = None,
) -> HiddenParamPrior:
    """The prior of ``params`` (in their order), with the user's kwargs replacing a
    parameter's values or range, as the package's own envs take them.

    :raises ValueError: on an unknown name or a bad value (naming the field)
    """
    if not isinstance(params, Mapping) or not params:
        raise ValueError(
            "params must be a non-empty mapping name -> Uniform(...) or Choice(...), "
            f"got {params!r}"
        )
    for name, param in params.items():
        if not isinstance(param, HiddenParam):
            raise TypeError(
                f"params[{name!r}] must be a Uniform(...) or Choice(...), "
                f"got {param!r} ({type(param).__name__})"
            )
    entries = {name: param.prior_entry(name) for name, param in params.items()}
    values = {n: v for n, (kind, v) in entries.items() if kind == "values"}
    ranges = {n: v for n, (kind, v) in entries.items() if kind == "ranges"}
    defaults = HiddenParamPrior(values, ranges, names=list(params))
    # the kwargs replace the parameters they name, as HiddenParamPrior.from_kwargs does
    return HiddenParamPrior._from_kwargs(
        defaults._params, lambda _field, param: param, hidden_param_values, hidden_param_range
    )
