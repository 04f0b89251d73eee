"""BaseEstimator: the parameters, fitted check and archive plumbing the models share."""

from __future__ import annotations

import copy
import inspect
import threading
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from types import MappingProxyType
from typing import Any, ClassVar, TypeVar

import numpy as np
import pandas as pd
import torch as th
from stable_baselines3.common.utils import get_device
from torch import nn

from sb3_hiddenparam.common import check_is_fitted
from sb3_hiddenparam.io import load_archive, save_archive
from sb3_hiddenparam.type_aliases import PathLike
from sb3_hiddenparam.version import __version__

SelfBaseEstimator = TypeVar("SelfBaseEstimator", bound="BaseEstimator")
#: Held while the global torch RNG is seeded to build a network (see ``_init_network``).
_GLOBAL_RNG_LOCK = threading.Lock()


def check_device(device: Any) -> th.device:
    """
    Resolve a device with SB3's ``get_device`` (``"auto"``: CUDA when available, else the CPU;
    ``"cuda"`` falls back to the CPU when CUDA is missing), with an error that names the field.

    :param device: ``"auto"``, ``"cpu"``, ``"cuda"``, ``"cuda:N"`` or a ``torch.device``
    :return: the device
    :raises ValueError: for anything else
    """
    if not isinstance(device, (str, th.device)):
        raise ValueError(
            f"device must be 'auto', 'cpu', 'cuda' or a torch.device, got {device!r} "
            f"({type(device).__name__})"
        )
    try:
        return get_device(device)
    except RuntimeError as error:
        raise ValueError(
            f"device must be 'auto', 'cpu', 'cuda' or a torch.device, got {device!r}: {error}"
        ) from error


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


class BaseEstimator:
    """
    The base of the models, after SB3's ``BaseAlgorithm`` and scikit-learn's ``BaseEstimator``.

    Every model follows one rule: the constructor validates its arguments, keeps each under its
    own name and builds ``self.network``; ``fit`` learns the weights and the statistics
    (attributes ending in ``_``) and returns ``self``; using a model before ``fit`` or ``load``
    raises :class:`~sb3_hiddenparam.common.NotFittedError`. :meth:`get_params` returns every
    constructor argument and :meth:`set_params` rebuilds the model as the constructor would,
    so ``sklearn.base.clone`` works.

    A subclass implements ``_build_network`` and sets ``_archive_kind`` (the kind its archives
    carry, checked on loading), ``_fitted_attribute`` (an attribute that is ``None`` until
    ``fit`` or ``load``), ``_fitted_attributes`` (all that ``fit`` sets),
    ``_unsaved_params`` (constructor arguments archives do not store: spaces, device, the
    progress bar, a world model), ``_shared_params`` (arguments that :meth:`__sklearn_clone__`
    passes on as they are instead of copying) and ``_renamed_params`` (old name -> new name of
    parameters, so that older archives still load).
    """

    _archive_kind: ClassVar[str]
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
        Every constructor argument, as the model holds it (``type(self)(**get_params())``
        builds an unfitted model with the same settings).

        :param deep: accepted for scikit-learn's signature; no parameter is a sub-estimator
            that is tuned through this one (an embedder's world model is a fitted input, not
            a part it fits), so it changes nothing
        :return: parameter name -> value
        """
        return {name: getattr(self, name) for name in self._param_names()}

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

    def _save_archive(
        self, path: PathLike, arrays: dict[str, np.ndarray], metadata: dict[str, Any]
    ) -> None:
        """
        Save the fitted model: its weights and ``arrays``, its parameters, ``metadata``, its
        history and the package version, as one safetensors archive (atomic, no pickle).

        :param path: destination file
        :param arrays: the fitted arrays besides the weights
        :param metadata: JSON-serialisable facts besides the parameters and history
        """
        self._check_is_fitted()
        save_archive(
            path,
            self._archive_kind,
            {**self._network_arrays(), **arrays},
            {
                "params": self._saved_params(),
                **metadata,
                "history": history_to_json(self.history_),
                "sb3_hiddenparam_version": __version__,
            },
        )

    @classmethod
    def _read_archive(cls, path: PathLike) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Read (and check) one of this class's archives: ``(arrays, metadata)``."""
        return load_archive(path, cls._archive_kind)

    @classmethod
    def _params_from_metadata(cls, metadata: Mapping[str, Any]) -> dict[str, Any]:
        """The saved parameters of an archive, old names (``_renamed_params``) made current."""
        params = dict(metadata["params"])
        for old, new in cls._renamed_params.items():
            if old in params and new not in params:
                params[new] = params.pop(old)
        return params

    def _restore(self, arrays: Mapping[str, np.ndarray], metadata: Mapping[str, Any]) -> None:
        """Load the weights and the history of an archive; the network goes to eval mode."""
        self._load_network_arrays(arrays)
        self.history_ = history_from_json(metadata.get("history"))
        self.network.eval()
