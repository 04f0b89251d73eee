"""Argument checks shared by the envs: a clear ``ValueError`` naming the field, and warnings."""

from __future__ import annotations

import functools
import inspect
from collections.abc import Mapping, Sequence
from typing import Any, TypeVar

import numpy as np
from gymnasium import logger
from gymnasium.error import ResetNeeded

__all__ = [
    "check_can_render",
    "check_positive_int",
    "check_render_mode",
    "check_reset",
    "configure_kwargs",
    "prior_kwarg",
    "warn_no_render_mode",
]


def prior_kwarg(
    name: str,
    hidden_param_values: Mapping[str, Any] | None,
    hidden_param_range: Mapping[str, Any] | None,
    default: str,
) -> str:
    """The constructor kwarg that set parameter ``name``'s prior (for an error message), else
    ``default`` (where the defaults set it)."""
    if name in (hidden_param_values or {}):
        return "hidden_param_values"
    return "hidden_param_range" if name in (hidden_param_range or {}) else default


def check_positive_int(field: str, value: Any) -> int:
    """Return ``value`` as an int or raise a ``ValueError`` naming ``field`` (bools refused)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{field} must be a positive int, got {value!r}")
    return int(value)


def check_render_mode(render_mode: Any, render_modes: Sequence[str]) -> None:
    """Raise a ``ValueError`` if ``render_mode`` is neither ``None`` nor one of ``render_modes``."""
    if render_mode is not None and render_mode not in render_modes:
        raise ValueError(
            f"render_mode must be None or one of {list(render_modes)}, got {render_mode!r}"
        )


def warn_no_render_mode(env_id: str, make: str = "make") -> None:
    """Gymnasium's warning for ``render()`` on an env made without a render mode.

    :param env_id: the env id shown in the advice, e.g. ``"HP-UAV-v0"``.
    :param make: ``"make"`` for a single env, ``"make_vec"`` for a vector env.
    """
    logger.warn(
        "You are calling render method without specifying any render mode. "
        "You can specify the render_mode at initialization, "
        f'e.g. gym.{make}("{env_id}", render_mode="rgb_array")'
    )


def check_reset(is_reset: bool, method: str = "step", vector: bool = False) -> None:
    """Raise Gymnasium's ``ResetNeeded`` if ``method`` is called before the first ``reset()``.

    :param is_reset: whether the env has been reset.
    :param method: the method called, e.g. ``"step"``.
    :param vector: a vector env (the advice says ``envs.reset()``).
    """
    if not is_reset:
        env = "envs" if vector else "env"
        raise ResetNeeded(f"Cannot call {method}() before reset(); call {env}.reset() first.")


def check_can_render(
    env_id: str, render_mode: str | None, is_reset: bool, vector: bool = False
) -> bool:
    """The start of ``render()``: whether there is a frame to draw.

    :param env_id: the env id shown in the warning's advice.
    :param render_mode: the env's render mode.
    :param is_reset: whether the env has been reset.
    :param vector: a vector env (advice for ``make_vec`` and ``envs.reset()``).
    :return: ``False`` without a render mode (after Gymnasium's warning), else ``True``.
    :raises ResetNeeded: with a render mode, before the first ``reset()``.
    """
    if render_mode is None:
        warn_no_render_mode(env_id, "make_vec" if vector else "make")
        return False
    check_reset(is_reset, "render", vector)
    return True


EnvClass = TypeVar("EnvClass", bound=type)


def configure_kwargs(cls: EnvClass) -> EnvClass:
    """
    A class decorator for an env whose ``__init__`` passes ``**kwargs`` on to the family's
    ``_configure`` (the keyword arguments its single and vector envs share, written once):
    ``__init__``'s signature shows them by name (``inspect.signature``, the docs, ``help``),
    and an unknown keyword argument raises a ``TypeError`` naming the env class and what it
    takes, before anything is built.

    :param cls: the env class (its ``__init__`` ends with ``**kwargs``)
    :return: the class
    """
    init = cls.__dict__["__init__"]
    own = [p for p in inspect.signature(init).parameters.values() if p.kind is not p.VAR_KEYWORD]
    names = {p.name for p in own}
    shared = [
        p
        for p in inspect.signature(cls._configure).parameters.values()  # type: ignore[attr-defined]
        if p.kind is p.KEYWORD_ONLY and p.name not in names
    ]
    signature = inspect.signature(init).replace(parameters=[*own, *shared])
    taken = {p.name for p in [*own, *shared]}

    @functools.wraps(init)
    def checked_init(self: Any, *args: Any, **kwargs: Any) -> None:
        unknown = sorted(set(kwargs) - taken)
        if unknown:
            raise TypeError(
                f"{cls.__name__}() got an unexpected keyword argument {unknown[0]!r}; it takes "
                f"{', '.join(p.name for p in signature.parameters.values() if p.name != 'self')}"
            )
        init(self, *args, **kwargs)

    checked_init.__signature__ = signature  # type: ignore[attr-defined]
    cls.__init__ = checked_init  # type: ignore[misc]
    return cls
