"""MLPWorldModel: a stateless world model, the reference the state-effect analysis compares
a stateful (GRU) world model against."""

from __future__ import annotations

import inspect
import math
from typing import Any

import numpy as np
import pandas as pd
import torch as th
from gymnasium import spaces
from tqdm.auto import tqdm

from sb3_hiddenparam.common import as_float_array, check_int
from sb3_hiddenparam.data.dataset import TrajectoryDataset, collection_facts
from sb3_hiddenparam.data.sources import BufferSource
from sb3_hiddenparam.models.base import derived_signature
from sb3_hiddenparam.models.recurrent import RecurrentWorldModel
from sb3_hiddenparam.models.torch_layers import MLPNetwork
from sb3_hiddenparam.models.transition import NORMALISATION, TransitionModel


class MLPWorldModel(TransitionModel):
    """
    A stateless world model: it predicts ``s_{t+1}`` from ``(s_t, a_t)`` alone, with no memory
    of the trajectory, so it cannot infer the hidden parameters (the paper's "non-stateful world
    model (an MLP)" of "Hidden Parameter State Effects").

    It is built to differ from :class:`~sb3_hiddenparam.models.RecurrentWorldModel` in the
    memory only, so that the ratio of their errors measures what the memory adds: the
    same decoder (``decoder_sizes``; its first layer reads the state and action, as the
    stateful decoder's skip connection does, and no memory), the same normalisation, L1 loss on
    the normalised state change, Adam with the same cosine-decayed learning rate, the same
    validation split, and the same budget: ``n_epochs`` passes over the trajectories,
    ``batch_size`` trajectories (all their transitions) per gradient step, so both models take
    the same number of steps on the same transitions. Pass the stateful model's settings
    (:meth:`matching`) to compare them fairly.

    Its arguments are the recurrent model's decoder and training settings
    (:data:`SHARED_SETTINGS`, with :class:`~sb3_hiddenparam.models.RecurrentWorldModel`'s
    defaults) and ``split_seed``:

    :param observation_space: a 1-D Box (default ``None``: the training data's)
    :param action_space: a Discrete or 1-D Box (default ``None``: the training data's)
    :param decoder_sizes: hidden layers of the MLP (at least one)
    :param learning_rate: Adam learning rate (cosine-decayed to 0 over training)
    :param batch_size: trajectories per gradient step
    :param n_epochs: passes over the training trajectories
    :param validation_fraction: share of trajectories held out for the validation loss
    :param max_grad_norm: gradient clipping
    :param device: ``"auto"``, ``"cpu"``, ``"cuda"`` or a ``torch.device``
    :param precision: ``"float32"``, ``"bfloat16"`` (mixed precision in training) or ``"auto"``
    :param seed: seed of the initial weights and the batches
    :param split_seed: seed of the validation split (default: ``seed``); a stateful model
        splits with its ``seed``, so :meth:`matching` passes it, and models of other seeds
        train on the same trajectories
    :param progress_bar: show a tqdm bar during ``fit``
    """

    _archive_kind = "MLPWorldModel"
    _fitted_attributes = (*NORMALISATION, "history_", "data_metadata_")
    network: MLPNetwork

    def __init__(
        self,
        observation_space: spaces.Box | None = None,
        action_space: spaces.Space | None = None,
        *,
        split_seed: int | None = None,
        **settings: Any,
    ) -> None:
        unknown = sorted(set(settings) - set(SHARED_SETTINGS))
        if unknown:
            raise TypeError(f"MLPWorldModel got an unexpected keyword argument {unknown[0]!r}")
        self._init_transition(
            {
                **_DEFAULTS,
                **settings,
                "observation_space": observation_space,
                "action_space": action_space,
            }
        )
        self.split_seed = None if split_seed is None else check_int(split_seed, "split_seed", low=0)
        self._build_when_ready()

    def _build_network(self) -> MLPNetwork:
        return MLPNetwork(self.obs_dim, self.action_space, self.decoder_sizes)

    @classmethod
    def matching(cls, world_model: RecurrentWorldModel, **overrides: Any) -> MLPWorldModel:
        """
        An unfitted stateless model with a stateful world model's spaces, decoder and training
        budget (learning rate, batch size, epochs, validation share, clipping, seed, device,
        precision).

        :param world_model: a fitted :class:`~sb3_hiddenparam.models.RecurrentWorldModel` (or
            :class:`~sb3_hiddenparam.models.TimeInvariantWorldModel`)
        :param overrides: settings to change (e.g. ``seed``, ``n_epochs``)
        :return: the model
        :raises TypeError: if ``world_model`` is not a recurrent world model
        """
        if not isinstance(world_model, RecurrentWorldModel):
            raise TypeError(
                "world_model must be a TimeInvariantWorldModel (or a RecurrentWorldModel), got "
                f"{type(world_model).__name__}"
            )
        params: dict[str, Any] = {name: getattr(world_model, name) for name in SHARED_SETTINGS}
        params["split_seed"] = world_model.seed
        params["progress_bar"] = False
        params.update(overrides)
        return cls(world_model.observation_space, world_model.action_space, **params)

    # ------------------------------------------------------------------ fit
    def fit(self, data: TrajectoryDataset | BufferSource, **buffer_options: Any) -> MLPWorldModel:
        """
        Train on ``data`` (a held-out share gives the validation loss in ``history_``).

        :param data: a :class:`TrajectoryDataset`, or an SB3 buffer or algorithm (read as in
            :meth:`RecurrentWorldModel.fit`, with ``buffer_options``)
        :param buffer_options: options of :meth:`TrajectoryDataset.from_buffer`
        :return: self
        """
        data = self._training_data(data, "MLPWorldModel.fit", buffer_options)
        with self._fitting():
            self._fit(data)
        return self

    def _fit(self, data: TrajectoryDataset) -> None:
        split_seed = self.seed if self.split_seed is None else self.split_seed
        train, val = self._validation_split(data, split_seed)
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
            total = th.zeros((), dtype=th.float64, device=self.device)  # no host sync per step
            for step in range(steps_per_epoch):
                rows = order[step * self.batch_size : (step + 1) * self.batch_size]
                with self._training_precision():
                    loss = self._loss({key: value[rows] for key, value in tensors.items()})
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                th.nn.utils.clip_grad_norm_(self.network.parameters(), self.max_grad_norm)
                optimizer.step()
                scheduler.step()
                total += loss.detach().double()
            record = {"epoch": epoch + 1, "train_loss": total.item() / steps_per_epoch}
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


#: The recurrent world model's arguments the stateless one takes: its decoder and its training
#: budget (the memory is what the two differ in).
SHARED_SETTINGS = (
    "decoder_sizes",
    "learning_rate",
    "batch_size",
    "n_epochs",
    "validation_fraction",
    "max_grad_norm",
    "device",
    "precision",
    "seed",
    "progress_bar",
)
_RECURRENT = inspect.signature(RecurrentWorldModel.__init__).parameters
_DEFAULTS = {name: _RECURRENT[name].default for name in SHARED_SETTINGS}
# the full signature (the shared settings and split_seed): what get_params, clone and the docs
# read
MLPWorldModel.__init__.__signature__ = derived_signature(  # type: ignore[attr-defined]
    RecurrentWorldModel.__init__,
    ("observation_space", "action_space", *SHARED_SETTINGS),
    extra=[
        inspect.Parameter(
            "split_seed", inspect.Parameter.KEYWORD_ONLY, default=None, annotation="int | None"
        )
    ],
)
