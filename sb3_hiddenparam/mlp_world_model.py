"""MLPWorldModel: a stateless world model, the reference the state-effect analysis compares
a stateful (GRU) world model against."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, cast

import numpy as np
import pandas as pd
import torch as th
from gymnasium import spaces
from torch import nn
from tqdm.auto import tqdm

from sb3_hiddenparam.base import BaseEstimator, archive_errors, check_device
from sb3_hiddenparam.buffers import BufferSource, as_trajectory_dataset
from sb3_hiddenparam.checkpoint import NORMALISATION
from sb3_hiddenparam.common import (
    as_float_array,
    check_bool,
    check_float,
    check_int,
    check_sizes,
    check_spaces,
    space_from_dict,
    space_to_dict,
)
from sb3_hiddenparam.data import TrajectoryDataset, collection_facts
from sb3_hiddenparam.torch_layers import ActionEncoder, action_dim, build_mlp
from sb3_hiddenparam.type_aliases import PathLike
from sb3_hiddenparam.world_model import (
    TimeInvariantWorldModel,
    TransitionModelMixin,
    check_trajectory_data,
)


class MLPNetwork(nn.Module):
    """
    The decoder of :class:`~sb3_hiddenparam.torch_layers.WorldModelNetwork` without its memory
    input: an MLP from the normalised state and the encoded action to the normalised state
    change.

    :param obs_dim: observation size
    :param action_space: the action space
    :param decoder_sizes: hidden layers (at least one)
    """

    def __init__(
        self, obs_dim: int, action_space: spaces.Space, decoder_sizes: Sequence[int]
    ) -> None:
        super().__init__()
        self.action_encoder = ActionEncoder(action_space)
        self.decoder = build_mlp(
            obs_dim + action_dim(action_space), obs_dim, decoder_sizes, nn.ReLU
        )

    def forward(self, obs: th.Tensor, act: th.Tensor) -> th.Tensor:
        return self.decoder(th.cat([obs, act], dim=-1))


class MLPWorldModel(TransitionModelMixin, BaseEstimator):
    """
    A stateless world model: it predicts ``s_{t+1}`` from ``(s_t, a_t)`` alone, with no memory
    of the trajectory, so it cannot infer the hidden parameters (the paper's "non-stateful world
    model (an MLP)" of "Hidden Parameter State Effects").

    It is built to differ from :class:`~sb3_hiddenparam.world_model.TimeInvariantWorldModel`
    in the memory only, so that the ratio of their errors measures what the memory adds: the
    same decoder (``decoder_sizes``; its first layer reads the state and action, as the
    stateful decoder's skip connection does, and no memory), the same normalisation, L1 loss on
    the normalised state change, Adam with the same cosine-decayed learning rate, the same
    validation split, and the same budget: ``n_epochs`` passes over the trajectories,
    ``batch_size`` trajectories (all their transitions) per gradient step, so both models take
    the same number of steps on the same transitions. Pass the stateful model's settings
    (:meth:`matching`) to compare them fairly.

    :param observation_space: a 1-D Box
    :param action_space: a Discrete or 1-D Box
    :param decoder_sizes: hidden layers of the MLP (at least one)
    :param learning_rate: Adam learning rate (cosine-decayed to 0 over training)
    :param batch_size: trajectories per gradient step
    :param n_epochs: passes over the training trajectories
    :param validation_fraction: share of trajectories held out for the validation loss
    :param max_grad_norm: gradient clipping
    :param device: ``"auto"``, ``"cpu"``, ``"cuda"`` or a ``torch.device``
    :param seed: seed of the initial weights and the batches
    :param split_seed: seed of the validation split (default: ``seed``); a stateful model
        splits with its ``seed``, so :meth:`matching` passes it, and models of other seeds
        train on the same trajectories
    :param progress_bar: show a tqdm bar during ``fit``
    """

    _archive_kind = "MLPWorldModel"
    _fitted_attribute = "obs_mean_"
    _unsaved_params = ("observation_space", "action_space", "device", "progress_bar")
    _fitted_attributes = (*NORMALISATION, "history_", "data_metadata_")
    network: MLPNetwork

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Space,
        *,
        decoder_sizes: Sequence[int] = (64, 64),
        learning_rate: float = 3e-3,
        batch_size: int = 256,
        n_epochs: int = 60,
        validation_fraction: float = 0.1,
        max_grad_norm: float = 10.0,
        device: th.device | str = "auto",
        seed: int = 0,
        split_seed: int | None = None,
        progress_bar: bool = True,
    ) -> None:
        check_spaces(observation_space, action_space)
        self.observation_space = observation_space
        self.action_space = action_space
        self.decoder_sizes = check_sizes(decoder_sizes, "decoder_sizes", allow_empty=False)
        self.learning_rate = check_float(learning_rate, "learning_rate", low=0.0, low_open=True)
        self.batch_size = check_int(batch_size, "batch_size", low=1)
        self.n_epochs = check_int(n_epochs, "n_epochs", low=0)
        self.validation_fraction = check_float(
            validation_fraction, "validation_fraction", low=0.0, high=1.0, high_open=True
        )
        self.max_grad_norm = check_float(max_grad_norm, "max_grad_norm", low=0.0, low_open=True)
        self.device = check_device(device)
        self.seed = check_int(seed, "seed", low=0)
        self.split_seed = None if split_seed is None else check_int(split_seed, "split_seed", low=0)
        self.progress_bar = check_bool(progress_bar, "progress_bar")
        self.obs_dim = int(observation_space.shape[0])
        self._init_network()
        self.obs_mean_: np.ndarray | None = None
        self.obs_std_: np.ndarray | None = None
        self.delta_mean_: np.ndarray | None = None
        self.delta_std_: np.ndarray | None = None
        self.history_: pd.DataFrame | None = None
        #: the training data's collection facts and ``digest``, as a world model keeps them
        self.data_metadata_: dict[str, Any] | None = None
        self._progress_position: int | None = None

    def _build_network(self) -> MLPNetwork:
        return MLPNetwork(self.obs_dim, self.action_space, self.decoder_sizes)

    @classmethod
    def matching(cls, world_model: TimeInvariantWorldModel, **overrides: Any) -> MLPWorldModel:
        """
        An unfitted stateless model with a stateful world model's spaces, decoder and training
        budget (learning rate, batch size, epochs, validation share, clipping, seed, device).

        :param world_model: a :class:`~sb3_hiddenparam.world_model.TimeInvariantWorldModel`
        :param overrides: settings to change (e.g. ``seed``, ``n_epochs``)
        :return: the model
        :raises TypeError: if ``world_model`` is not a ``TimeInvariantWorldModel``
        """
        if not isinstance(world_model, TimeInvariantWorldModel):
            raise TypeError(
                f"world_model must be a TimeInvariantWorldModel, got {type(world_model).__name__}"
            )
        params: dict[str, Any] = {
            name: getattr(world_model, name)
            for name in (
                "decoder_sizes",
                "learning_rate",
                "batch_size",
                "n_epochs",
                "validation_fraction",
                "max_grad_norm",
                "device",
                "seed",
            )
        }
        params["split_seed"] = world_model.seed
        params["progress_bar"] = False
        params.update(overrides)
        return cls(world_model.observation_space, world_model.action_space, **params)

    # ------------------------------------------------------------------ fit
    def fit(self, data: TrajectoryDataset | BufferSource, **buffer_options: Any) -> MLPWorldModel:
        """
        Train on ``data`` (a held-out share gives the validation loss in ``history_``).

        :param data: a :class:`TrajectoryDataset`, or an SB3 buffer or algorithm (read as in
            :meth:`TimeInvariantWorldModel.fit`, with ``buffer_options``)
        :param buffer_options: options of :meth:`TrajectoryDataset.from_buffer`
        :return: self
        """
        data = as_trajectory_dataset(
            data, self.observation_space, "MLPWorldModel.fit", **buffer_options
        )
        check_trajectory_data(data, self.observation_space, self.action_space)
        with self._fitting():
            self._fit(data)
        return self

    def _fit(self, data: TrajectoryDataset) -> None:
        if self.validation_fraction > 0 and len(data) >= 10:
            train, val = data.split(
                self.validation_fraction,
                seed=self.seed if self.split_seed is None else self.split_seed,
            )
        else:
            train, val = data, None
        self._fit_normalisation(train)
        tensors = self._tensors(train)
        val_tensors = self._tensors(val) if val is not None else None
        steps_per_epoch = max(1, math.ceil(len(train) / self.batch_size))
        optimizer = th.optim.Adam(self.network.parameters(), lr=self.learning_rate)
        scheduler = th.optim.lr_scheduler.CosineAnnealingLR(
            optimizer, T_max=max(steps_per_epoch * self.n_epochs, 1)
        )
        rng = np.random.default_rng(self.seed)
        history = []
        bar = tqdm(
            range(self.n_epochs),
            desc="fit MLP world model",
            unit="epoch",
            disable=not self.progress_bar,
            position=self._progress_position,
        )
        for epoch in bar:
            self.network.train()
            order = th.as_tensor(rng.permutation(len(train)), device=self.device)
            total = 0.0
            for step in range(steps_per_epoch):
                rows = order[step * self.batch_size : (step + 1) * self.batch_size]
                loss = self._loss({key: value[rows] for key, value in tensors.items()})
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                th.nn.utils.clip_grad_norm_(self.network.parameters(), self.max_grad_norm)
                optimizer.step()
                scheduler.step()
                total += loss.item()
            record = {"epoch": epoch + 1, "train_loss": total / steps_per_epoch}
            if val_tensors is not None:
                self.network.eval()
                with th.no_grad():
                    record["val_loss"] = self._loss(val_tensors).item()
            history.append(record)
            bar.set_postfix({k: f"{v:.4f}" for k, v in record.items() if k != "epoch"})
        bar.close()
        self.network.eval()
        self.history_ = pd.DataFrame(history)
        self.data_metadata_ = {**collection_facts(data.metadata), "digest": data.digest()}

    def _loss(self, batch: dict[str, th.Tensor]) -> th.Tensor:
        """The masked L1 loss, averaged as the stateful model's (per transition and entry)."""
        obs, act, delta, lengths = batch["obs"], batch["act"], batch["delta"], batch["lengths"]
        t = obs.shape[1]
        mask = (th.arange(t, device=obs.device)[None, :] < lengths[:, None]).float()
        pred = self.network(obs, act)
        return ((pred - delta).abs().sum(-1) * mask).sum() / (mask.sum() * self.obs_dim)

    # ------------------------------------------------------------------ inference
    @th.no_grad()
    def predict(self, observations: Any, actions: Any) -> np.ndarray:
        """
        Predict the next observations.

        :param observations: (..., obs_dim)
        :param actions: (...) integers for a Discrete space, else (..., act_dim)
        :return: predicted next observations (..., obs_dim)
        """
        self._check_is_fitted()
        obs = as_float_array(observations, "observations", last_dim=self.obs_dim)
        lead = obs.shape[:-1]
        act = self._check_actions(actions, lead)
        obs_t, act_t = self._encode_transition_inputs(obs, act)
        stats = self._normalisation()
        delta_std = th.as_tensor(stats["delta_std_"], device=self.device)
        delta_mean = th.as_tensor(stats["delta_mean_"], device=self.device)
        delta = self.network(obs_t, act_t) * delta_std + delta_mean
        return obs + delta.cpu().numpy().reshape(obs.shape)

    # ------------------------------------------------------------------ files
    def save(self, path: PathLike) -> None:
        """
        Save weights, normalisation and settings to one safetensors file (atomic, no pickle).

        :param path: destination file
        """
        self._save_archive(
            path,
            self._normalisation_arrays(),
            {
                "observation_space": space_to_dict(self.observation_space),
                "action_space": space_to_dict(self.action_space),
                "data_metadata": self.data_metadata_,
            },
        )

    @classmethod
    def load(cls, path: PathLike, device: th.device | str = "auto") -> MLPWorldModel:
        """
        Load a model saved by :meth:`save`; loading runs no code from the file.

        :param path: the file
        :param device: where to put the network
        :return: the fitted model
        """
        device = check_device(device)
        arrays, metadata = cls._read_archive(path)
        with archive_errors(path, cls._archive_kind):
            model = cls(
                cast(spaces.Box, space_from_dict(metadata["observation_space"])),
                space_from_dict(metadata["action_space"]),
                device=device,
                progress_bar=False,
                **cls._params_from_metadata(metadata),
            )
            model._restore(arrays, metadata)
            model._load_normalisation(arrays)
            model.data_metadata_ = metadata.get("data_metadata")
        return model
