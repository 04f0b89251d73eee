"""BaseEstimator: the parameters, fitted check and archive plumbing the models share."""

from __future__ import annotations

import copy
import inspect
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from types import MappingProxyType
from typing import Any, ClassVar, TypeVar, cast

import numpy as np
import pandas as pd
import torch as th
from stable_baselines3.common.utils import get_device
from torch import nn

from sb3_hiddenparam.common import check_is_fitted
from sb3_hiddenparam.io import archive_kind, load_archive, save_archive
from sb3_hiddenparam.type_aliases import PathLike
from sb3_hiddenparam.version import __version__

SelfBaseEstimator = TypeVar("SelfBaseEstimator", bound="BaseEstimator")
T = TypeVar("T")
#: Held while the global torch RNG is seeded to build a network (see ``_init_network``).
_GLOBAL_RNG_LOCK = threading.Lock()


def check_device(device: Any) -> th.device:
    """
    Resolve a device as SB3's ``get_device`` does (``"auto"``: CUDA when available, else the
    CPU), with errors that name the field; unlike SB3, a CUDA device that is not there
    (``"cuda"`` without CUDA, ``"cuda:3"`` on a machine with fewer GPUs) is an error, never a
    silent fall-back to the CPU.

    :param device: ``"auto"``, ``"cpu"``, ``"cuda"``, ``"cuda:N"`` or a ``torch.device``
    :return: the device
    :raises ValueError: for anything else, or a CUDA device this machine does not have
    """
    if not isinstance(device, (str, th.device)):
        raise ValueError(
            f"device must be 'auto', 'cpu', 'cuda' or a torch.device, got {device!r} "
            f"({type(device).__name__})"
        )
    try:
        asked = th.device("cuda" if device == "auto" else device)
    except RuntimeError as error:
        raise ValueError(
            f"device must be 'auto', 'cpu', 'cuda' or a torch.device, got {device!r}: {error}"
        ) from error
    if asked.type == "cuda" and device != "auto":
        count = th.cuda.device_count() if th.cuda.is_available() else 0
        if (asked.index or 0) >= count:
            there = f"{count} CUDA device(s)" if count else "no CUDA device (torch sees none)"
            raise ValueError(
                f"device {str(device)!r} is not there: this machine has {there}; use "
                "device='auto' (CUDA when present, else the CPU) or 'cpu'"
            )
    return get_device(device)


def history_to_json(history: pd.DataFrame | None) -> dict[str, list] | None:
    """
    A training history as JSON-serialisable columns.

    :param history: the history (``None`` stays ``None``)
    :return: column name -> values
    """
    return None if history is None else history.to_dict(orient="list")


def history_from_json(history: Any) -> pd.DataFrame | None:
    """
    Undo :func:`history_to_json`.

    :param history: columns, a list of per-epoch records, or ``None``
    :return: the history as a DataFrame, or ``None``
    """
    return None if history is None else pd.DataFrame(history)


@contextmanager
def archive_errors(path: PathLike, kind: str) -> Iterator[None]:
    """
    Turn what reading a malformed (but checksum-valid) archive raises into one ``ValueError``
    that names the file and the kind.

    :param path: the archive
    :param kind: the kind it should hold
    """
    try:
        yield
    except (KeyError, TypeError, RuntimeError, ValueError, AttributeError) as error:
        raise ValueError(f"{path} does not hold a valid {kind}: {error}") from error


def derived_signature(
    source: Callable[..., Any],
    names: Sequence[str] | None = None,
    *,
    defaults: Mapping[str, Any] | None = None,
    extra: Sequence[inspect.Parameter] = (),
) -> inspect.Signature:
    """
    The signature of a constructor that takes ``source``'s parameters (those of ``names``, in
    ``source``'s order; default: all), with other ``defaults`` and ``extra`` keyword-only
    parameters before the last one (``progress_bar``): for a model whose arguments are
    another's (``TimeInvariantWorldModel``'s are ``RecurrentWorldModel``'s), so that
    ``get_params``, ``clone`` and the docs see them (``inspect.signature`` reads
    ``__signature__``).

    :param source: the other constructor
    :param names: the parameters kept (``self`` always)
    :param defaults: parameter name -> its default here
    :param extra: more keyword-only parameters
    :return: the signature
    """
    signature = inspect.signature(source)
    kept = [
        p.replace(default=(defaults or {}).get(p.name, p.default))
        for p in signature.parameters.values()
        if names is None or p.name == "self" or p.name in names
    ]
    return signature.replace(parameters=[*kept[:-1], *extra, kept[-1]])


def _subclasses(cls: type[T]) -> list[type[T]]:
    """Every subclass of ``cls``, depth first."""
    found: list[type[T]] = []
    for direct in cls.__subclasses__():
        found += [direct, *_subclasses(direct)]
    return found


class BaseEstimator:
    """
    The base of the models, after SB3's ``BaseAlgorithm`` and scikit-learn's ``BaseEstimator``.

    Every model follows one rule: the constructor validates its arguments, keeps each under its
    own name and builds ``self.network`` (a world model given no spaces builds it in ``fit``,
    for the data's spaces); ``fit`` learns the weights and the statistics (attributes ending
    in ``_``) and returns ``self``; using a model before ``fit`` or ``load`` raises
    :class:`~sb3_hiddenparam.common.NotFittedError`. :meth:`get_params` returns every
    constructor argument as given and :meth:`set_params` rebuilds the model as the constructor
    would, so ``sklearn.base.clone`` works.

    :meth:`save` and :meth:`load` are written here once (SB3's ``base_class`` pattern): an
    archive holds the weights, the parameters, the history and what a model adds through the
    hooks :meth:`_archive_arrays`, :meth:`_archive_metadata`, :meth:`_archive_inputs` and
    :meth:`_restore`.

    A subclass implements ``_build_network`` and sets ``_archive_kind`` (the kind its archives
    carry, checked on loading; ``_read_kinds``: other kinds of the same format it reads),
    ``_fitted_attribute`` (an attribute that is ``None`` until ``fit`` or ``load``),
    ``_fitted_attributes`` (all that ``fit`` sets), ``_unsaved_params`` (constructor arguments
    archives do not store: spaces, device, the progress bar, a world model), ``_shared_params``
    (arguments that :meth:`__sklearn_clone__` passes on as they are instead of copying) and
    ``_renamed_params`` (old name -> new name of parameters, so that older archives still
    load). Arguments whose attribute holds a resolved value (a space taken from the data, a
    default size) keep the argument as given in ``self._arguments``.
    """

    _archive_kind: ClassVar[str]
    #: other archive kinds the class reads (the same format under another model's name)
    _read_kinds: ClassVar[tuple[str, ...]] = ()
    _fitted_attribute: ClassVar[str]
    _unsaved_params: ClassVar[tuple[str, ...]] = ("progress_bar",)
    _shared_params: ClassVar[tuple[str, ...]] = ()
    _renamed_params: ClassVar[Mapping[str, str]] = MappingProxyType({})
    _fitted_attributes: ClassVar[tuple[str, ...]] = ("history_",)

    network: nn.Module
    _initial_weights: dict[str, th.Tensor]
    history_: pd.DataFrame | None
    seed: int
    device: th.device

    # ------------------------------------------------------------------ network and fit
    def _build_network(self) -> nn.Module:
        """Build the network from the parameters (:meth:`_init_network` seeds it)."""
        raise NotImplementedError

    def _init_network(self) -> None:
        """
        Build ``self.network`` with its initial weights, seeded by ``seed``, on ``device``, and
        keep a copy of them for :meth:`_fitting`. The global torch RNG is seeded for this and
        restored after, under a lock, so models built in several threads at once get the same
        weights as built one by one.
        """
        with _GLOBAL_RNG_LOCK, th.random.fork_rng(devices=[]):
            th.manual_seed(self.seed)
            self.network = self._build_network().to(self.device)
        self._initial_weights = {
            name: value.detach().clone() for name, value in self.network.state_dict().items()
        }

    @contextmanager
    def _fitting(self) -> Iterator[None]:
        """
        Around a fit: it starts from the initial weights and no fitted state (so fitting twice
        gives what fitting once does; the weights are copied back, so fits running in threads
        never touch the global RNG), and a fit that fails or is interrupted leaves the model
        unfitted, with no half-fitted state that could be used or saved by mistake.
        """
        self._clear_fitted_state()
        self.network.load_state_dict(self._initial_weights)
        try:
            yield
        except BaseException:
            self._clear_fitted_state()
            raise

    def _clear_fitted_state(self) -> None:
        """Set every fitted attribute (``_fitted_attributes``) back to ``None``."""
        for name in self._fitted_attributes:
            setattr(self, name, None)

    # ------------------------------------------------------------------ parameters
    @classmethod
    def _param_names(cls) -> list[str]:
        """The constructor's parameter names, in order."""
        signature = inspect.signature(cls.__init__)
        return [
            p.name
            for p in signature.parameters.values()
            if p.name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
        ]

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """
        Every constructor argument as it was given (``type(self)(**get_params())`` builds an
        unfitted model with the same settings).

        :param deep: accepted for scikit-learn's signature; no parameter is a sub-estimator
            that is tuned through this one (an embedder's world model is a fitted input, not
            a part it fits), so it changes nothing
        :return: parameter name -> value
        """
        given = self.__dict__.get("_arguments", {})
        return {name: given.get(name, getattr(self, name)) for name in self._param_names()}

    def set_params(self: SelfBaseEstimator, **params: Any) -> SelfBaseEstimator:
        """
        Change parameters. The model is rebuilt as the constructor builds it with the new
        settings: the arguments are validated, the network is built again (seeded initial
        weights) and the fitted state is cleared, so a changed network-shaping parameter can
        never leave weights of the old shape behind; call ``fit`` again. A bad value raises
        and leaves the model as it was.

        :param params: parameter name -> new value
        :return: self
        """
        if not params:
            return self
        names = self._param_names()
        unknown = sorted(set(params) - set(names))
        if unknown:
            raise ValueError(
                f"{type(self).__name__} has no parameter {', '.join(map(repr, unknown))}; "
                f"valid parameters: {', '.join(names)}"
            )
        rebuilt = type(self)(**{**self.get_params(deep=False), **params})
        self.__dict__.clear()
        self.__dict__.update(rebuilt.__dict__)
        return self

    def __sklearn_clone__(self: SelfBaseEstimator) -> SelfBaseEstimator:
        """
        An unfitted model with equal parameters (what ``sklearn.base.clone`` returns): the
        parameters are deep-copied, except ``_shared_params`` (an embedder keeps its fitted
        world model).
        """
        params = {
            name: value if name in self._shared_params else copy.deepcopy(value)
            for name, value in self.get_params(deep=False).items()
        }
        return type(self)(**params)

    def __sklearn_is_fitted__(self) -> bool:
        """Whether ``fit`` or ``load`` has run (``sklearn.utils.validation.check_is_fitted``)."""
        return getattr(self, self._fitted_attribute, None) is not None

    def __sklearn_tags__(self) -> Any:
        """scikit-learn's estimator tags (from 1.6, which ``check_is_fitted`` reads): a model
        that needs ``fit`` and takes no target."""
        from sklearn.utils import Tags, TargetTags

        return Tags(estimator_type=None, target_tags=TargetTags(required=False))

    def _check_is_fitted(self) -> None:
        """Raise :class:`~sb3_hiddenparam.common.NotFittedError` before ``fit``/``load``."""
        check_is_fitted(self, self._fitted_attribute)

    def _saved_params(self) -> dict[str, Any]:
        """The parameters archives store: JSON-serialisable, ``_unsaved_params`` left out."""
        return {
            name: list(value) if isinstance(value, tuple) else value
            for name, value in self.get_params(deep=False).items()
            if name not in self._unsaved_params
        }

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in self._saved_params().items())
        return f"{type(self).__name__}({params})"

    # ------------------------------------------------------------------ archives
    def save(self, path: PathLike) -> None:
        """
        Save the fitted model as one safetensors archive (atomic, no pickle): its weights, its
        parameters, its training history, the package version and what the model adds
        (:meth:`_archive_arrays`, :meth:`_archive_metadata`).

        :param path: destination file
        """
        self._check_is_fitted()
        save_archive(
            path,
            self._archive_kind,
            {**self._network_arrays(), **self._archive_arrays()},
            {
                "params": self._saved_params(),
                **self._archive_metadata(),
                "history": history_to_json(self.history_),
                "sb3_hiddenparam_version": __version__,
            },
        )

    @classmethod
    def load(
        cls: type[SelfBaseEstimator], path: PathLike, device: Any = "auto"
    ) -> SelfBaseEstimator:
        """
        Load a model saved by :meth:`save`; loading runs no code from the file (arrays and
        JSON only, checked: kind, version, SHA-256).

        :param path: the file
        :param device: where to put the network (``"auto"``, ``"cpu"``, ``"cuda"``, ...)
        :return: the fitted model
        """
        return cls._load(path, device=check_device(device))

    @classmethod
    def _load(cls: type[SelfBaseEstimator], path: PathLike, **inputs: Any) -> SelfBaseEstimator:
        """
        The body of :meth:`load`: read and check the archive, check ``inputs`` against it (what
        archives do not hold: the device, an embedder's world model), build the model with its
        saved parameters and the arguments :meth:`_archive_inputs` makes of the metadata and
        the inputs, then :meth:`_restore` the fitted state.
        """
        # an archive of a subclass (a TimeInvariantWorldModel's, read by RecurrentWorldModel)
        # loads as that subclass; the class's own kinds load as the class
        kind = archive_kind(path)
        target = next((sub for sub in _subclasses(cls) if sub._archive_kind == kind), cls)
        arrays, metadata = load_archive(path, (target._archive_kind, *target._read_kinds))
        target._check_archive_inputs(path, metadata, inputs)
        with archive_errors(path, target._archive_kind):
            arguments = {
                **target._archive_inputs(metadata, inputs),
                "progress_bar": False,
                **target._params_from_metadata(metadata),
            }
            model = cast(Any, target)(**arguments)  # every model takes progress_bar
            model._restore(arrays, metadata)
        return model

    def _network_arrays(self) -> dict[str, np.ndarray]:
        """The network's weights as NumPy arrays named ``network.<state-dict key>``."""
        return {
            f"network.{k}": v.detach().cpu().numpy() for k, v in self.network.state_dict().items()
        }

    def _load_network_arrays(self, arrays: Mapping[str, np.ndarray]) -> None:
        """Load weights written by :meth:`_network_arrays` (all of them, no others)."""
        prefix = "network."
        state = {
            k[len(prefix) :]: th.as_tensor(v) for k, v in arrays.items() if k.startswith(prefix)
        }
        self.network.load_state_dict(state, strict=True)

    def _archive_arrays(self) -> dict[str, np.ndarray]:
        """Hook: the fitted arrays an archive holds besides the weights (default: none)."""
        return {}

    def _archive_metadata(self) -> dict[str, Any]:
        """Hook: JSON facts an archive holds besides the parameters and the history."""
        return {}

    @classmethod
    def _check_archive_inputs(
        cls, path: PathLike, metadata: Mapping[str, Any], inputs: Mapping[str, Any]
    ) -> None:
        """Hook: raise if the inputs given to ``load`` do not fit the archive (default: none
        to check)."""

    @classmethod
    def _archive_inputs(
        cls, metadata: Mapping[str, Any], inputs: Mapping[str, Any]
    ) -> dict[str, Any]:
        """Hook: the constructor arguments of a loaded model besides its saved parameters,
        from the archive's metadata and the inputs given to ``load`` (default: the inputs)."""
        return dict(inputs)

    @classmethod
    def _params_from_metadata(cls, metadata: Mapping[str, Any]) -> dict[str, Any]:
        """The saved parameters of an archive, old names (``_renamed_params``) made current."""
        params = dict(metadata["params"])
        for old, new in cls._renamed_params.items():
            if old in params and new not in params:
                params[new] = params.pop(old)
        return params

    def _restore(self, arrays: Mapping[str, np.ndarray], metadata: Mapping[str, Any]) -> None:
        """Load the weights and the history of an archive, then what the model adds (a
        subclass extends this); the network goes to eval mode."""
        self._load_network_arrays(arrays)
        self.history_ = history_from_json(metadata.get("history"))
        self.network.eval()
