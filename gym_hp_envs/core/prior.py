"""The prior over an env's hidden parameters, and the reset option ``options["hidden_params"]``."""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from gym_hp_envs.core.checks import prior_kwarg

__all__ = [
    "HiddenParamPrior",
    "OverrideCheck",
    "ParamKind",
    "hidden_params_option",
]

ParamKind = Literal["discrete", "uniform"]
#: A further check of a validated reset override (e.g. physical limits); raises ``ValueError``.
OverrideCheck = Callable[[Mapping[str, Any]], None]


@dataclass(frozen=True)
class _Param:
    """One validated parameter of a prior.

    :param kind: ``"discrete"`` (uniform over ``values``) or ``"uniform"`` (over ``[low, high]``).
    :param values: the sorted, de-duplicated set (empty for ``"uniform"``).
    :param low: the smallest value (set minimum or range low).
    :param high: the largest value (set maximum or range high).
    """

    kind: ParamKind
    values: tuple[float, ...]
    low: float
    high: float


def _is_real(x: Any) -> bool:
    """Whether ``x`` is a real number (bools and strings excluded)."""
    return isinstance(x, numbers.Real) and not isinstance(x, bool | np.bool_)


def _check_scalar(field: str, x: Any) -> float:
    """Return ``x`` as a finite python float or raise a ``ValueError`` naming ``field``."""
    if isinstance(x, np.ndarray) and x.ndim == 0:
        x = x[()]
    if not _is_real(x):
        raise ValueError(f"{field} must be a finite real number, got {x!r} ({type(x).__name__})")
    value = float(x)
    if not math.isfinite(value):
        raise ValueError(f"{field} must be a finite real number, got {value!r}")
    return value


def _check_discrete(field: str, values: Any) -> _Param:
    """Validate a discrete value set.

    :param field: the name used in error messages, e.g. ``hidden_param_values['gravity_scale']``.
    :param values: a non-empty sequence (or 1-D array) of finite numbers.
    :return: the validated parameter.
    """
    if isinstance(values, str | bytes) or not isinstance(values, Sequence | np.ndarray):
        raise ValueError(
            f"{field} must be a sequence of finite numbers such as [0.75, 1.0, 1.25], "
            f"got {values!r} ({type(values).__name__})"
        )
    if isinstance(values, np.ndarray) and values.ndim != 1:
        raise ValueError(
            f"{field} must be a 1-D sequence of finite numbers, got an array of shape "
            f"{values.shape}"
        )
    if len(values) == 0:
        raise ValueError(f"{field} must hold at least one value, got an empty set {values!r}")
    checked = [_check_scalar(f"{field}[{i}]", v) for i, v in enumerate(values)]
    unique = tuple(float(v) for v in np.unique(np.asarray(checked, dtype=np.float64)))
    return _Param("discrete", unique, unique[0], unique[-1])


def _check_range(field: str, bounds: Any) -> _Param:
    """Validate a continuous uniform range.

    :param field: the name used in error messages, e.g. ``hidden_param_range['gravity_scale']``.
    :param bounds: a ``(low, high)`` pair of finite numbers with ``low <= high``.
    :return: the validated parameter.
    """
    if (
        isinstance(bounds, str | bytes)
        or not isinstance(bounds, Sequence | np.ndarray)
        or (isinstance(bounds, np.ndarray) and bounds.ndim != 1)
        or len(bounds) != 2
    ):
        raise ValueError(
            f"{field} must be a (low, high) tuple of two finite numbers such as (0.5, 1.5), "
            f"got {bounds!r} ({type(bounds).__name__})"
        )
    low = _check_scalar(f"{field}[0] (low)", bounds[0])
    high = _check_scalar(f"{field}[1] (high)", bounds[1])
    if low > high:
        raise ValueError(f"{field} must have low <= high, got low={low!r} > high={high!r}")
    return _Param("uniform", (), low, high)


def _check_mapping(field: str, mapping: Any) -> Mapping[str, Any]:
    """Check that ``mapping`` is a mapping with string keys."""
    if not isinstance(mapping, Mapping):
        raise ValueError(
            f"{field} must be a dict mapping parameter names to values, "
            f"got {mapping!r} ({type(mapping).__name__})"
        )
    for key in mapping:
        if not isinstance(key, str):
            raise ValueError(f"{field} keys must be parameter names (str), got {key!r}")
    return mapping


class HiddenParamPrior:
    """The prior over an environment's named hidden parameters.

    Each parameter is either a discrete set of values, drawn uniformly, or a continuous uniform
    range ``(low, high)``. Parameters are drawn in ``names`` order, so that sampling from a seeded
    generator is reproducible.

    :param values: discrete value sets, by parameter name.
    :param ranges: continuous ``(low, high)`` ranges, by parameter name.
    :param names: the order of the parameters (draw order); defaults to the keys of ``values``
        followed by those of ``ranges``.
    """

    def __init__(
        self,
        values: Mapping[str, Sequence[float]] | None = None,
        ranges: Mapping[str, tuple[float, float]] | None = None,
        *,
        names: Sequence[str] | None = None,
    ) -> None:
        values = _check_mapping("values", {} if values is None else values)
        ranges = _check_mapping("ranges", {} if ranges is None else ranges)
        params: dict[str, _Param] = {}
        for name, vals in values.items():
            params[name] = _check_discrete(f"values[{name!r}]", vals)
        for name, bounds in ranges.items():
            if name in params:
                raise ValueError(
                    f"Parameter {name!r} is in both values and ranges; give it in only one"
                )
            params[name] = _check_range(f"ranges[{name!r}]", bounds)
        self._init(params, names)

    def _init(self, params: dict[str, _Param], names: Sequence[str] | None) -> None:
        """Set the validated parameters, in ``names`` order."""
        if names is None:
            names = tuple(params)
        if isinstance(names, str) or sorted(names) != sorted(params):
            raise ValueError(
                f"names must list each parameter exactly once, expected a permutation of "
                f"{sorted(params)}, got {names!r}"
            )
        self._names: tuple[str, ...] = tuple(names)
        self._positive: tuple[str, ...] = ()
        self._params: dict[str, _Param] = {name: params[name] for name in self._names}
        self._arrays: dict[str, np.ndarray] = {}
        for name, param in self._params.items():
            array = np.asarray(param.values, dtype=np.float64)
            array.flags.writeable = False
            self._arrays[name] = array

    @classmethod
    def _from_params(cls, params: dict[str, _Param], names: Sequence[str]) -> HiddenParamPrior:
        """Build a prior from already validated parameters."""
        prior = cls.__new__(cls)
        prior._init(params, names)
        return prior

    @classmethod
    def from_kwargs(
        cls,
        defaults: Mapping[str, Sequence[float]],
        hidden_param_values: Mapping[str, Sequence[float]] | None = None,
        hidden_param_range: Mapping[str, tuple[float, float]] | None = None,
        *,
        positive: Sequence[str] = (),
    ) -> HiddenParamPrior:
        """Build an environment's prior from its defaults and the user's constructor kwargs.

        :param defaults: the environment's default discrete sets; its keys are the known
            parameter names, in draw order.
        :param hidden_param_values: discrete sets that replace the defaults, by name.
        :param hidden_param_range: continuous ``(low, high)`` ranges that replace the defaults,
            by name.
        :param positive: the parameters that must be > 0, in the prior and in every override.
        :return: the prior.
        :raises ValueError: on an unknown name, a name given in both kwargs, or invalid values.
        """
        prior = cls._from_kwargs(defaults, _check_discrete, hidden_param_values, hidden_param_range)
        prior._require_positive(positive, hidden_param_values, hidden_param_range)
        return prior

    def _require_positive(
        self,
        names: Sequence[str],
        hidden_param_values: Mapping[str, Any] | None,
        hidden_param_range: Mapping[str, Any] | None,
    ) -> None:
        """Record that ``names`` must be > 0; raise, naming the kwarg, if the prior allows less."""
        for name in names:
            low = self._params[name].low
            if low <= 0:
                field = prior_kwarg(name, hidden_param_values, hidden_param_range, "defaults")
                raise ValueError(
                    f"{field}[{name!r}] (its lowest value) must be > 0 for {name!r}, got {low!r}"
                )
        self._positive = tuple(names)

    @classmethod
    def from_range_kwargs(
        cls,
        default_ranges: Mapping[str, tuple[float, float]],
        hidden_param_values: Mapping[str, Sequence[float]] | None = None,
        hidden_param_range: Mapping[str, tuple[float, float]] | None = None,
    ) -> HiddenParamPrior:
        """As :meth:`from_kwargs`, for an environment whose defaults are continuous ranges.

        :param default_ranges: the default ``(low, high)`` ranges; its keys are the known
            parameter names, in draw order (none: an empty prior).
        :param hidden_param_values: discrete sets that replace the defaults, by name.
        :param hidden_param_range: continuous ranges that replace the defaults, by name.
        :return: the prior.
        :raises ValueError: as :meth:`from_kwargs`.
        """
        return cls._from_kwargs(
            default_ranges, _check_range, hidden_param_values, hidden_param_range
        )

    @classmethod
    def _from_kwargs(
        cls,
        defaults: Mapping[str, Any],
        check_default: Callable[[str, Any], _Param],
        hidden_param_values: Mapping[str, Sequence[float]] | None,
        hidden_param_range: Mapping[str, tuple[float, float]] | None,
    ) -> HiddenParamPrior:
        """:meth:`from_kwargs` with ``check_default`` validating each default."""
        defaults = _check_mapping("defaults", defaults)
        values = _check_mapping(
            "hidden_param_values", {} if hidden_param_values is None else hidden_param_values
        )
        ranges = _check_mapping(
            "hidden_param_range", {} if hidden_param_range is None else hidden_param_range
        )
        known = tuple(defaults)
        for field, given in (("hidden_param_values", values), ("hidden_param_range", ranges)):
            unknown = [name for name in given if name not in defaults]
            if unknown:
                raise ValueError(
                    f"{field} has unknown hidden parameter(s) {unknown}; "
                    f"the known ones are {list(known)}"
                )
        both = [name for name in values if name in ranges]
        if both:
            raise ValueError(
                f"Hidden parameter(s) {both} are in both hidden_param_values and "
                "hidden_param_range; give each one in only one of them"
            )
        params: dict[str, _Param] = {}
        for name in known:
            if name in values:
                params[name] = _check_discrete(f"hidden_param_values[{name!r}]", values[name])
            elif name in ranges:
                params[name] = _check_range(f"hidden_param_range[{name!r}]", ranges[name])
            else:
                params[name] = check_default(f"defaults[{name!r}]", defaults[name])
        return cls._from_params(params, known)

    @property
    def names(self) -> tuple[str, ...]:
        """The parameter names, in draw order."""
        return self._names

    @property
    def is_discrete(self) -> bool:
        """Whether every parameter is a discrete set."""
        return all(param.kind == "discrete" for param in self._params.values())

    def _get(self, name: str) -> _Param:
        """Return the parameter ``name`` or raise a ``ValueError`` listing the known ones."""
        try:
            return self._params[name]
        except KeyError:
            raise ValueError(
                f"Unknown hidden parameter {name!r}; the known ones are {list(self._names)}"
            ) from None

    def kind(self, name: str) -> ParamKind:
        """The kind of a parameter.

        :param name: the parameter name.
        :return: ``"discrete"`` or ``"uniform"``.
        """
        return self._get(name).kind

    def values(self, name: str) -> np.ndarray:
        """The sorted discrete value set of a parameter.

        :param name: the parameter name.
        :return: a read-only float64 array.
        :raises ValueError: if the parameter is a continuous range.
        """
        if self._get(name).kind != "discrete":
            raise ValueError(
                f"Hidden parameter {name!r} is a continuous range, not a discrete set; "
                "use bounds(name) instead"
            )
        return self._arrays[name]

    def bounds(self, name: str) -> tuple[float, float]:
        """The smallest and largest value of a parameter.

        :param name: the parameter name.
        :return: ``(min, max)`` of the discrete set, or the range's ``(low, high)``.
        """
        param = self._get(name)
        return param.low, param.high

    def sample(self, rng: np.random.Generator) -> dict[str, float]:
        """Draw one value of every parameter.

        :param rng: the generator to draw from (e.g. ``env.np_random``).
        :return: the values as python floats, by name.
        """
        out: dict[str, float] = {}
        for name, param in self._params.items():
            if param.kind == "discrete":
                out[name] = param.values[int(rng.integers(len(param.values)))]
            else:
                out[name] = float(rng.uniform(param.low, param.high))
        return out

    def sample_batch(self, rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
        """Draw ``n`` independent values of every parameter.

        :param rng: the generator to draw from (e.g. a vector env's ``np_random``).
        :param n: the number of draws.
        :return: float64 arrays of shape ``(n,)``, by name.
        """
        out: dict[str, np.ndarray] = {}
        for name, param in self._params.items():
            if param.kind == "discrete":
                out[name] = self._arrays[name][rng.integers(len(param.values), size=n)]
            else:
                out[name] = rng.uniform(param.low, param.high, size=n)
        return out

    def _check_override_names(self, hidden_params: Any) -> Mapping[str, Any]:
        """Check that an override is a mapping of known names."""
        hidden_params = _check_mapping("options['hidden_params']", hidden_params)
        unknown = [name for name in hidden_params if name not in self._params]
        if unknown:
            raise ValueError(
                f"options['hidden_params'] has unknown hidden parameter(s) {unknown}; "
                f"the known ones are {list(self._names)}"
            )
        return hidden_params

    def resolve_override(self, hidden_params: Mapping[str, float]) -> dict[str, float]:
        """Validate values passed as ``reset(options={"hidden_params": {...}})``.

        Values outside the prior are allowed (out-of-range test splits).

        :param hidden_params: fixed values for some or all parameters, by name.
        :return: the given values as python floats; the caller draws the missing ones.
        :raises ValueError: on an unknown name or a non-finite value.
        """
        hidden_params = self._check_override_names(hidden_params)
        override = {
            name: _check_scalar(f"options['hidden_params'][{name!r}]", value)
            for name, value in hidden_params.items()
        }
        self._check_positive(override)
        return override

    def _check_positive(self, override: Mapping[str, Any]) -> None:
        """Raise if an override gives a parameter that must be > 0 a value that is not."""
        for name in self._positive:
            if name in override and np.any(np.asarray(override[name]) <= 0):
                raise ValueError(
                    f"options['hidden_params'][{name!r}] must be > 0 for {name!r}, got "
                    f"{override[name]!r}"
                )

    def resolve_override_batch(
        self, hidden_params: Mapping[str, float | np.ndarray], n: int
    ) -> dict[str, np.ndarray]:
        """Validate values passed to a vector env's ``reset(options={"hidden_params": {...}})``.

        :param hidden_params: by name, a scalar (for every sub-env) or an array of shape ``(n,)``.
        :param n: the number of sub-environments.
        :return: float64 arrays of shape ``(n,)``, by name; the caller draws the missing ones.
        :raises ValueError: on an unknown name, a wrong shape or a non-finite value.
        """
        hidden_params = self._check_override_names(hidden_params)
        out: dict[str, np.ndarray] = {}
        for name, value in hidden_params.items():
            field = f"options['hidden_params'][{name!r}]"
            if _is_real(value) or (isinstance(value, np.ndarray) and value.ndim == 0):
                out[name] = np.full(n, _check_scalar(field, value), dtype=np.float64)
                continue
            try:
                array = np.asarray(value)
            except (TypeError, ValueError) as e:
                raise ValueError(
                    f"{field} must be a scalar or an array of shape ({n},), got {value!r}"
                ) from e
            if array.ndim == 0:
                _check_scalar(field, value)  # not a real number: raises
            if array.shape != (n,):
                raise ValueError(
                    f"{field} must be a scalar or an array of shape ({n},) (one value per "
                    f"sub-env), got shape {array.shape}"
                )
            if array.dtype.kind not in "iuf":
                raise ValueError(
                    f"{field} must hold real numbers, got an array of dtype {array.dtype}"
                )
            array = array.astype(np.float64)  # always a copy
            if not np.all(np.isfinite(array)):
                raise ValueError(f"{field} must hold finite numbers, got {array!r}")
            out[name] = array
        self._check_positive(out)
        return out

    def _example(self) -> str:
        """An example override for error messages, e.g. ``{'gravity_scale': 0.75}``."""
        if not self._names:
            return "{}"
        name = self._names[0]
        return f"{{{name!r}: {self._params[name].low!r}}}"

    def parse_options(
        self,
        options: Mapping[str, Any] | None,
        n: int | None = None,
        check: OverrideCheck | None = None,
    ) -> dict[str, Any]:
        """Validate the hidden-parameter override of ``reset(options=...)``.

        :param options: the ``options`` passed to ``reset`` (``None``, or a dict whose
            ``"hidden_params"`` fixes some or all parameters for one episode).
        :param n: ``None`` for a single env (each value a scalar), or a vector env's number of
            sub-envs (each value a scalar or an array of shape ``(n,)``).
        :param check: a further check of the validated override (e.g. physical limits).
        :return: the override by name, as python floats (or float64 arrays ``(n,)``); empty
            without one.
        :raises ValueError: on a malformed ``options``, an unknown name or a bad value or shape.
        """
        hidden_params = hidden_params_option(options, self._example())
        if hidden_params is None:
            override: dict[str, Any] = {}
        elif n is None:
            override = self.resolve_override(hidden_params)
        else:
            override = self.resolve_override_batch(hidden_params, n)
        if check is not None:
            check(override)
        return override

    def draw(
        self,
        rng: np.random.Generator,
        options: Mapping[str, Any] | None = None,
        check: OverrideCheck | None = None,
    ) -> dict[str, float]:
        """The parameters of a new episode: the reset contract of a single env in one call.

        Validates the override in ``options`` (:meth:`parse_options`), then always draws every
        parameter from ``rng`` (so that what is drawn next, e.g. the start state, does not
        depend on the override), then replaces the drawn values by the override.

        :param rng: the env's ``np_random``.
        :param options: the ``options`` passed to ``reset``.
        :param check: a further check of the validated override (e.g. physical limits).
        :return: one python float per parameter, by name, in draw order.
        """
        override = self.parse_options(options, None, check)
        params = self.sample(rng)
        params.update(override)
        return params

    def draw_batch(
        self,
        rng: np.random.Generator,
        n: int,
        options: Mapping[str, Any] | None = None,
        check: OverrideCheck | None = None,
    ) -> dict[str, np.ndarray]:
        """The parameters of ``n`` new episodes: the reset contract of a vector env in one call.

        As :meth:`draw`, with ``n`` values of each parameter (:meth:`sample_batch`).

        :param rng: the vector env's ``np_random``.
        :param n: the number of sub-environments.
        :param options: the ``options`` passed to ``reset``.
        :param check: a further check of the validated override (e.g. physical limits).
        :return: float64 arrays of shape ``(n,)``, by name, in draw order.
        """
        override = self.parse_options(options, n, check)
        params = self.sample_batch(rng, n)
        params.update(override)
        return params

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """A JSON-serialisable description of the prior, rebuilt by :meth:`from_dict`.

        :return: e.g. ``{"gravity_scale": {"kind": "discrete", "values": [0.75, 1.0, 1.25]}}``
            or ``{"gravity_scale": {"kind": "uniform", "low": 0.5, "high": 1.5}}``.
        """
        out: dict[str, dict[str, Any]] = {}
        for name, param in self._params.items():
            if param.kind == "discrete":
                out[name] = {"kind": "discrete", "values": list(param.values)}
            else:
                out[name] = {"kind": "uniform", "low": param.low, "high": param.high}
        return out

    @classmethod
    def from_dict(cls, d: Mapping[str, Mapping[str, Any]]) -> HiddenParamPrior:
        """Rebuild a prior from :meth:`to_dict`'s output, validating it.

        :param d: the description; its key order is the draw order.
        :return: the prior.
        :raises ValueError: if the description is malformed.
        """
        d = _check_mapping("d", d)
        params: dict[str, _Param] = {}
        for name, spec in d.items():
            field = f"d[{name!r}]"
            if not isinstance(spec, Mapping):
                raise ValueError(
                    f"{field} must be a dict with a 'kind' key, got {spec!r} "
                    f"({type(spec).__name__})"
                )
            kind = spec.get("kind")
            expected = {"discrete": {"kind", "values"}, "uniform": {"kind", "low", "high"}}
            if kind not in expected:
                raise ValueError(f"{field}['kind'] must be 'discrete' or 'uniform', got {kind!r}")
            if set(spec) != expected[kind]:
                raise ValueError(
                    f"{field} of kind {kind!r} must have exactly the keys "
                    f"{sorted(expected[kind])}, got {sorted(spec)}"
                )
            if kind == "discrete":
                params[name] = _check_discrete(f"{field}['values']", spec["values"])
            else:
                params[name] = _check_range(field, (spec["low"], spec["high"]))
        return cls._from_params(params, tuple(d))

    def __repr__(self) -> str:
        parts = []
        for name, param in self._params.items():
            if param.kind == "discrete":
                parts.append(f"{name}=discrete{list(param.values)}")
            else:
                parts.append(f"{name}=uniform({param.low}, {param.high})")
        return f"{type(self).__name__}({', '.join(parts)})"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, HiddenParamPrior):
            return NotImplemented
        return self._names == other._names and self._params == other._params

    def __hash__(self) -> int:
        return hash((self._names, tuple(self._params.values())))


def hidden_params_option(options: Mapping[str, Any] | None, example: str) -> Any:
    """Return ``options["hidden_params"]`` of a ``reset`` call (``None`` if not given).

    :param options: the ``options`` passed to ``reset``.
    :param example: an example override for error messages, e.g. ``"{'gravity_scale': 0.9}"``.
    :raises ValueError: if ``options`` is not a dict, or ``options["hidden_params"]`` not a dict.
    """
    if options is None:
        return None
    if not isinstance(options, Mapping):
        raise ValueError(
            f"options must be a dict or None, got {options!r} ({type(options).__name__})"
        )
    hidden_params = options.get("hidden_params")
    if "hidden_params" in options and not isinstance(hidden_params, Mapping):
        raise ValueError(
            "options['hidden_params'] must be a dict mapping parameter names to values, "
            f"e.g. {example}, got {hidden_params!r} ({type(hidden_params).__name__})"
        )
    return hidden_params
