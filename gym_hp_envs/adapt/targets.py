"""Where the hidden parameters of a wrapped env act: MuJoCo model fields and env attributes.

:class:`Targets` resolves each parameter's target on the env when the wrapper is built (a bad
name raises, naming the choices), keeps the original values, and at every reset writes them
back before it writes the episode's values, so nothing leaks from one episode to the next.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from gym_hp_envs.adapt.params import HiddenParam

__all__ = ["MUJOCO_FIELDS", "Targets"]

#: The MuJoCo targets: ``field -> (object type, what a value must be)``.
MUJOCO_FIELDS = {
    "body_mass": ("body", "positive"),
    "geom_friction": ("geom", "non-negative"),
    "dof_damping": ("joint", "non-negative"),
    "actuator_gear": ("actuator", "of the original's sign, not zero"),
    "gravity": (None, "not positive (pointing down)"),
}
#: Limits of classic-control attributes: ``class name -> {attribute: rule}``; every attribute
#: named here must be positive.
CLASSIC_POSITIVE = {
    "CartPoleEnv": ("gravity", "masscart", "masspole", "length", "force_mag", "tau"),
    "PendulumEnv": ("g", "m", "l", "max_speed", "max_torque", "dt"),
    "AcrobotEnv": (
        "LINK_LENGTH_1",
        "LINK_LENGTH_2",
        "LINK_MASS_1",
        "LINK_MASS_2",
        "LINK_COM_POS_1",
        "LINK_COM_POS_2",
        "LINK_MOI",
        "dt",
    ),
    "Continuous_MountainCarEnv": ("power", "max_speed"),
}
RULES: dict[str, Callable[[float, float], bool]] = {
    "positive": lambda value, _original: value > 0,
    "non-negative": lambda value, _original: value >= 0,
    "of the original's sign, not zero": lambda value, original: value * original > 0,
    "not positive (pointing down)": lambda value, _original: value <= 0,
    "finite": lambda value, _original: math.isfinite(value),
}


@dataclass
class _Target:
    """One resolved target: where it is, its original value and what a value must be.

    :param kind: ``"attribute"`` or a key of :data:`MUJOCO_FIELDS`
    :param where: the attribute's name, or the MuJoCo object's index
    :param extra: what is scaled alike (a body's inertia, a joint's dofs' damping)
    """

    env: Any
    kind: str
    where: Any
    description: str
    original: float
    rule: str
    extra: np.ndarray | None = None

    def write(self, value: float) -> None:
        """Write ``value`` (what :meth:`Targets.value` gives) into the env."""
        if self.kind == "attribute":
            old = getattr(self.env, self.where)
            setattr(self.env, self.where, type(old)(value) if isinstance(old, int) else value)
            _recompute(self.env, self.where)
            return
        model = self.env.model
        if self.kind == "gravity":
            model.opt.gravity[2] = value
        elif self.kind == "body_mass":  # the inertia scaled with the mass
            model.body_mass[self.where] = value
            assert self.extra is not None  # the inertia, kept with the mass
            model.body_inertia[self.where] = self.extra * (value / self.original)
        elif self.kind == "geom_friction":
            model.geom_friction[self.where, 0] = value
        elif self.kind == "dof_damping":
            start, stop = self.where
            first = self.original
            assert self.extra is not None  # the dofs' damping, kept with the joint
            model.dof_damping[start:stop] = self.extra * (value / first) if first else value
        else:
            model.actuator_gear[self.where, 0] = value


def _is_mujoco(env: Any) -> bool:
    return hasattr(env, "model") and hasattr(env, "data") and hasattr(env.model, "body_mass")


def _mujoco_target(env: Any, name: str, target: str) -> _Target:
    import mujoco

    model = env.model
    field_name, _, object_name = target.partition(":")
    if field_name not in MUJOCO_FIELDS:
        raise ValueError(
            f"params[{name!r}]: target {target!r} is not a MuJoCo target; give one of "
            f"{[f + ':<name>' if MUJOCO_FIELDS[f][0] else f for f in MUJOCO_FIELDS]}"
        )
    kind, rule = MUJOCO_FIELDS[field_name]
    if kind is None:
        gravity = float(model.opt.gravity[2])
        return _Target(env, "gravity", None, "the gravity's z component", gravity, rule)
    obj = getattr(mujoco.mjtObj, f"mjOBJ_{kind.upper()}")
    index = mujoco.mj_name2id(model, obj, object_name)
    if kind == "actuator" and index < 0:  # an unnamed actuator, by the joint it drives
        joint = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, object_name)
        driving = [i for i in range(model.nu) if joint >= 0 and model.actuator_trnid[i, 0] == joint]
        index = driving[0] if driving else -1
    if index < 0:
        count = getattr(model, f"n{kind if kind != 'joint' else 'jnt'}")
        names = [mujoco.mj_id2name(model, obj, i) for i in range(count)]
        if kind == "actuator":  # or the joints they drive
            names = [
                name
                or mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, model.actuator_trnid[i, 0])
                for i, name in enumerate(names)
            ]
        plural = "bodies" if kind == "body" else f"{kind}s"
        raise ValueError(
            f"params[{name!r}]: the model of {type(env).__name__} has no {kind} named "
            f"{object_name!r}; its {plural} are {[n for n in names if n]}"
        )
    label = f"the {field_name.split('_')[1]} of {kind} {object_name!r}"
    if field_name == "body_mass":
        mass = float(model.body_mass[index])
        return _Target(env, field_name, index, label, mass, rule, model.body_inertia[index].copy())
    if field_name == "geom_friction":
        return _Target(env, field_name, index, label, float(model.geom_friction[index, 0]), rule)
    if field_name == "dof_damping":
        start = int(model.jnt_dofadr[index])
        stop = start + {0: 6, 1: 3}.get(int(model.jnt_type[index]), 1)  # free, ball, else 1
        damping = model.dof_damping[start:stop].copy()
        return _Target(env, field_name, (start, stop), label, float(damping[0]), rule, damping)
    return _Target(env, field_name, index, label, float(model.actuator_gear[index, 0]), rule)


def _attribute_target(env: Any, name: str, target: str) -> _Target:
    value = getattr(env, target, None)
    if not _is_number(value):
        attributes = {**{k: v for c in type(env).__mro__ for k, v in vars(c).items()}, **vars(env)}
        numeric = sorted(a for a, v in attributes.items() if a[0] != "_" and _is_number(v))
        what = "has no attribute" if value is None else "has a non-numeric attribute"
        raise ValueError(
            f"params[{name!r}]: {type(env).__name__} {what} {target!r}; its numeric "
            f"attributes are {numeric}"
        )
    rule = "positive" if target in CLASSIC_POSITIVE.get(type(env).__name__, ()) else "finite"
    label = f"{type(env).__name__}.{target}"
    return _Target(env, "attribute", target, label, float(value), rule)  # type: ignore[arg-type]


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float | np.floating | np.integer) and not isinstance(value, bool)


def _recompute(env: Any, target: str) -> None:
    """Recompute what an env caches from the attribute ``target`` (CartPole's masses)."""
    if type(env).__name__ == "CartPoleEnv" and target in ("masscart", "masspole", "length"):
        env.total_mass = env.masspole + env.masscart
        env.polemass_length = env.masspole * env.length


class Targets:
    """The targets of ``params`` on ``env`` (``env.unwrapped``), resolved and checked.

    :param env: the unwrapped env the parameters act on
    :param params: the hidden parameters, by name
    """

    def __init__(self, env: Any, params: Mapping[str, HiddenParam]) -> None:
        self._scale = {name: param.scale for name, param in params.items()}
        resolve = _mujoco_target if _is_mujoco(env) else _attribute_target
        self._targets = {
            name: resolve(env, name, param.target or name) for name, param in params.items()
        }

    def value(self, name: str, drawn: float) -> float:
        """What parameter ``name`` with the drawn value ``drawn`` writes into the env."""
        target = self._targets[name]
        return target.original * drawn if self._scale[name] else drawn

    def check(self, values: Mapping[str, Any], field: str) -> None:
        """Raise a ``ValueError`` naming ``field`` if a value breaks its target's physics."""
        for name, drawn in values.items():
            target = self._targets[name]
            for value in np.atleast_1d(np.asarray(drawn, dtype=np.float64)):
                written = self.value(name, float(value))
                if not RULES[target.rule](written, target.original):
                    scaled = (
                        f" (times the original {target.original:g})" if self._scale[name] else ""
                    )
                    raise ValueError(
                        f"{field}[{name!r}] = {float(value)!r}{scaled} sets {target.description} "
                        f"to {written!r}; it must be {target.rule}"
                    )

    def restore(self) -> None:
        """Write every original value back."""
        for target in self._targets.values():
            target.write(target.original)

    def apply(self, values: Mapping[str, float]) -> None:
        """Restore the originals, then write the episode's ``values``."""
        self.restore()
        for name, drawn in values.items():
            self._targets[name].write(self.value(name, float(drawn)))
