"""TimeInvariantWorldModel: the paper's GRU world model, with or without time-invariant memory."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, cast

import numpy as np
import pandas as pd
import torch as th
from gymnasium import spaces
from tqdm.auto import tqdm

from sb3_hiddenparam.common import (
    as_float_array,
    check_is_fitted,
    check_spaces,
    space_from_dict,
    space_to_dict,
)
from sb3_hiddenparam.data import TrajectoryDataset
from sb3_hiddenparam.io import load_archive, save_archive
from sb3_hiddenparam.torch_layers import WorldModelNetwork
from sb3_hiddenparam.type_aliases import PathLike
from sb3_hiddenparam.version import __version__

_ARCHIVE_KIND = "TimeInvariantWorldModel"
_MEMORY_INPUTS = ("transition", "state_action")


def get_device(device: th.device | str = "auto") -> th.device:
    """``"auto"`` picks CUDA when available, else the CPU."""
    if device == "auto":
        return th.device("cuda" if th.cuda.is_available() else "cpu")
    return th.device(device)


class TimeInvariantWorldModel:
    """
    GRU world model with an MLP encoder and decoder and a skip connection around the GRU
    (the decoder sees the state and action directly). It predicts the normalised state change
    ``(s_{t+1} - s_t - mean) / std`` with an L1 loss.

    ``time_invariant=False`` is the paper's baseline training. ``time_invariant=True`` adds the
    permuted-memory loss: each prediction is made a second time with the memory of another
    time step of the same trajectory, ``h_{p(t)}`` for a random permutation ``p``, so that only
    information that holds for the whole trajectory (the hidden parameters) pays to keep.
    ``invariant_size=k`` is the paper's alternative: only the first ``k`` memory units are
    permuted (time-invariant), the rest are a regular memory. ``ordinary_loss_weight`` weighs
    the loss with the memory of the right time step against the permuted one: 1 is the paper's
    sum; 0 trains on permuted memories only, so that the memory cannot keep transient
    information that helps the next prediction (such as the last state change) at all.

    Like SB3's models, the constructor builds the network; ``fit`` learns the weights and the
    normalisation (attributes ending in ``_``) and returns ``self``.

    :param observation_space: a 1-D Box
    :param action_space: a Discrete or 1-D Box
    :param hidden_size: GRU memory size
    :param time_invariant: add the permuted-memory loss
    :param invariant_size: size of the time-invariant part of the memory (default: all of it)
    :param ordinary_loss_weight: weight of the loss with the true (unpermuted) memory; the
        permuted loss has weight 1 (the paper: 1; 0: permuted memories only; the history then has no
        ``train_loss``, which is not computed, but ``val_loss`` as always)
    :param memory_input: what the GRU reads at step t: ``"transition"`` (s_t, a_t, s_{t+1} - s_t),
        so that memory index t summarises exactly t transitions, or ``"state_action"``
        (s_t, a_t), the paper's literal equations
    :param encoder_sizes: hidden layers of the encoder MLP
    :param decoder_sizes: hidden layers of the decoder MLP
    :param embed_size: encoder output (GRU input) size
    :param learning_rate: Adam learning rate (cosine-decayed to 0 over training)
    :param batch_size: trajectories per gradient step
    :param n_epochs: passes over the training trajectories
    :param validation_fraction: share of trajectories held out for the validation loss
    :param max_grad_norm: gradient clipping
    :param device: ``"auto"``, ``"cpu"`` or ``"cuda"``
    :param seed: seed of the initial weights, the batches and the permutations
    :param progress_bar: show a tqdm bar during ``fit``
    """

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Space,
        *,
        hidden_size: int = 32,
        time_invariant: bool = True,
        invariant_size: int | None = None,
        ordinary_loss_weight: float = 1.0,
        memory_input: str = "transition",
        encoder_sizes: Sequence[int] = (64,),
        decoder_sizes: Sequence[int] = (64, 64),
        embed_size: int = 64,
        learning_rate: float = 3e-3,
        batch_size: int = 256,
        n_epochs: int = 60,
        validation_fraction: float = 0.1,
        max_grad_norm: float = 10.0,
        device: th.device | str = "auto",
        seed: int = 0,
        progress_bar: bool = True,
    ) -> None:
        check_spaces(observation_space, action_space)
        if hidden_size < 1:
            raise ValueError(f"hidden_size must be >= 1, got {hidden_size}")
        if invariant_size is not None and not 1 <= invariant_size <= hidden_size:
            raise ValueError(
                f"invariant_size must lie in [1, hidden_size={hidden_size}], got {invariant_size}"
            )
        if not (math.isfinite(ordinary_loss_weight) and ordinary_loss_weight >= 0):
            raise ValueError(
                f"ordinary_loss_weight must be a finite number >= 0, got {ordinary_loss_weight!r}"
            )
        if not time_invariant and ordinary_loss_weight == 0:
            raise ValueError(
                "ordinary_loss_weight=0 leaves a baseline model (time_invariant=False) nothing to "
                "train on; use a positive weight"
            )
        if memory_input not in _MEMORY_INPUTS:
            raise ValueError(f"memory_input must be one of {_MEMORY_INPUTS}, got {memory_input!r}")
        if not 0.0 <= validation_fraction < 1.0:
            raise ValueError(f"validation_fraction must lie in [0, 1), got {validation_fraction}")
        self.observation_space = observation_space
        self.action_space = action_space
        self.hidden_size = int(hidden_size)
        self.time_invariant = bool(time_invariant)
        self.invariant_size = int(invariant_size or hidden_size)
        self.ordinary_loss_weight = float(ordinary_loss_weight)
        self.memory_input = memory_input
        self.encoder_sizes = tuple(int(s) for s in encoder_sizes)
        self.decoder_sizes = tuple(int(s) for s in decoder_sizes)
        self.embed_size = int(embed_size)
        self.learning_rate = float(learning_rate)
        self.batch_size = int(batch_size)
        self.n_epochs = int(n_epochs)
        self.validation_fraction = float(validation_fraction)
        self.max_grad_norm = float(max_grad_norm)
        self.device = get_device(device)
        self.seed = int(seed)
        self.progress_bar = progress_bar
        self.obs_dim = int(observation_space.shape[0])
        with th.random.fork_rng(devices=[]):
            th.manual_seed(self.seed)
            self.network = WorldModelNetwork(
                self.obs_dim,
                action_space,
                self.hidden_size,
                self.encoder_sizes,
                self.decoder_sizes,
                self.embed_size,
                self.memory_input,
            ).to(self.device)
        # fitted state
        self.obs_mean_: np.ndarray | None = None
        self.obs_std_: np.ndarray | None = None
        self.delta_mean_: np.ndarray | None = None
        self.delta_std_: np.ndarray | None = None
        self.history_: pd.DataFrame | None = None
        self._progress_position: int | None = None  # tqdm row when fitted beside other models

    # ------------------------------------------------------------------ params
    def get_params(self) -> dict[str, Any]:
        """The constructor arguments (JSON-serialisable, spaces excluded)."""
        return {
            "hidden_size": self.hidden_size,
            "time_invariant": self.time_invariant,
            "invariant_size": self.invariant_size,
            "ordinary_loss_weight": self.ordinary_loss_weight,
            "memory_input": self.memory_input,
            "encoder_sizes": list(self.encoder_sizes),
            "decoder_sizes": list(self.decoder_sizes),
            "embed_size": self.embed_size,
            "learning_rate": self.learning_rate,
            "batch_size": self.batch_size,
            "n_epochs": self.n_epochs,
            "validation_fraction": self.validation_fraction,
            "max_grad_norm": self.max_grad_norm,
            "seed": self.seed,
        }

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({params})"

    # ------------------------------------------------------------------ tensors
    def _check_data(self, data: TrajectoryDataset) -> None:
        if not isinstance(data, TrajectoryDataset):
            raise TypeError(f"data must be a TrajectoryDataset, got {type(data).__name__}")
        if data.obs_dim != self.obs_dim:
            raise ValueError(
                f"data has obs_dim {data.obs_dim}, but the model was built for "
                f"observation_space {self.observation_space} (obs_dim {self.obs_dim})"
            )
        if type(data.action_space) is not type(self.action_space) or (
            data.action_space.shape != self.action_space.shape
        ):
            raise ValueError(
                f"data has action_space {data.action_space}, the model {self.action_space}"
            )
        if isinstance(self.action_space, spaces.Discrete):
            low, high = self.action_space.start, self.action_space.start + self.action_space.n
            if data.actions.min() < low or data.actions.max() >= high:
                raise ValueError(
                    f"data has actions in [{data.actions.min()}, {data.actions.max()}], outside "
                    f"[{low}, {high}) of the model's {self.action_space}"
                )

    def _tensors(self, data: TrajectoryDataset) -> dict[str, th.Tensor]:
        """Normalised sequences of ``data`` on the model's device."""
        assert self.obs_mean_ is not None and self.obs_std_ is not None
        assert self.delta_mean_ is not None and self.delta_std_ is not None
        dev = self.device
        obs = th.as_tensor(data.observations, device=dev)
        delta = obs[:, 1:] - obs[:, :-1]
        obs_mean = th.as_tensor(self.obs_mean_, device=dev)
        obs_std = th.as_tensor(self.obs_std_, device=dev)
        d_mean = th.as_tensor(self.delta_mean_, device=dev)
        d_std = th.as_tensor(self.delta_std_, device=dev)
        with th.no_grad():
            act = self.network.action_encoder(th.as_tensor(data.actions, device=dev))
        return {
            "obs": (obs[:, :-1] - obs_mean) / obs_std,
            "act": act,
            "delta": (delta - d_mean) / d_std,
            "lengths": th.as_tensor(data.lengths, device=dev),
        }

    def _fit_normalisation(self, data: TrajectoryDataset) -> None:
        mask = data.transition_mask
        obs = data.observations[:, :-1][mask].astype(np.float64)
        delta = (data.observations[:, 1:] - data.observations[:, :-1])[mask].astype(np.float64)

        def std(x: np.ndarray) -> np.ndarray:
            s = x.std(axis=0)
            return np.where(s > 1e-8, s, 1.0)

        self.obs_mean_ = obs.mean(axis=0).astype(np.float32)
        self.obs_std_ = std(obs).astype(np.float32)
        self.delta_mean_ = delta.mean(axis=0).astype(np.float32)
        self.delta_std_ = std(delta).astype(np.float32)

    def _losses(
        self, batch: dict[str, th.Tensor], generator: th.Generator | None
    ) -> tuple[th.Tensor | None, th.Tensor | None]:
        """Masked L1 losses: with the true memory (None in training with weight 0, where it is
        not trained on and so not computed), and with permuted memory (or None)."""
        obs, act, delta, lengths = batch["obs"], batch["act"], batch["delta"], batch["lengths"]
        n, t = obs.shape[:2]
        net = self.network
        memory = net.memory(obs, act, delta)  # (n, t+1, H): one GRU call over the sequence
        mask = (th.arange(t, device=obs.device)[None, :] < lengths[:, None]).float()
        denom = mask.sum() * self.obs_dim
        projected_input = net.project_input(obs, act)  # (n, t, D): the skip connection
        loss = None  # weight 0: a quarter less work; the validation loss still reports it
        if self.ordinary_loss_weight > 0 or not net.training:
            pred = net.decode_projected(net.project_memory(memory[:, :t]) + projected_input)
            loss = ((pred - delta).abs().sum(-1) * mask).sum() / denom
        if not self.time_invariant:
            return loss, None
        # p(t): a random permutation of the valid memory indices {0..L}, one per trajectory,
        # applied by one gather; the state-action projection is shared with the first pass
        keys = th.rand(n, t + 1, device=obs.device, generator=generator)
        invalid = th.arange(t + 1, device=obs.device)[None, :] > lengths[:, None]
        perm = keys.masked_fill(invalid, 2.0).argsort(dim=1)[:, :t]
        k = self.invariant_size
        shuffled = memory[..., :k].gather(1, perm[..., None].expand(n, t, k))
        projected = net.project_memory(shuffled, slice(0, k))
        if k < self.hidden_size:
            projected = projected + net.project_memory(memory[:, :t, k:], slice(k, None))
        pred_perm = net.decode_projected(projected + projected_input)
        loss_perm = ((pred_perm - delta).abs().sum(-1) * mask).sum() / denom
        return loss, loss_perm

    # ------------------------------------------------------------------ fit
    def fit(self, data: TrajectoryDataset) -> TimeInvariantWorldModel:
        """
        Train on ``data`` (a held-out share gives the validation loss in ``history_``).

        :param data: training trajectories
        :return: self
        """
        self._check_data(data)
        rng = np.random.default_rng(self.seed)
        if self.validation_fraction > 0 and len(data) >= 10:
            train, val = data.split(self.validation_fraction, seed=self.seed)
        else:
            train, val = data, None
        self._fit_normalisation(train)
        tensors = self._tensors(train)
        val_tensors = self._tensors(val) if val is not None else None
        n = len(train)
        steps_per_epoch = max(1, math.ceil(n / self.batch_size))
        total_steps = steps_per_epoch * self.n_epochs
        optimizer = th.optim.Adam(self.network.parameters(), lr=self.learning_rate)
        scheduler = th.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=max(total_steps, 1))
        generator = th.Generator(device=self.device)
        generator.manual_seed(self.seed)
        history = []
        label = "time-invariant" if self.time_invariant else "baseline"
        bar = tqdm(
            range(self.n_epochs),
            desc=f"fit {label} world model",
            unit="epoch",
            disable=not self.progress_bar,
            position=self._progress_position,
            leave=True,
        )
        for epoch in bar:
            self.network.train()
            order = th.as_tensor(rng.permutation(n), device=self.device)
            sums = np.zeros(2)
            for step in range(steps_per_epoch):
                rows = order[step * self.batch_size : (step + 1) * self.batch_size]
                batch = {key: value[rows] for key, value in tensors.items()}
                loss, loss_perm = self._losses(batch, generator)
                if loss is None or loss_perm is None:
                    total = loss_perm if loss is None else loss
                else:  # the paper's sum for weight 1 (multiplying by 1.0 is exact)
                    total = self.ordinary_loss_weight * loss + loss_perm
                assert total is not None
                optimizer.zero_grad(set_to_none=True)
                total.backward()
                th.nn.utils.clip_grad_norm_(self.network.parameters(), self.max_grad_norm)
                optimizer.step()
                scheduler.step()
                sums += [0.0 if x is None else x.item() for x in (loss, loss_perm)]
            record = {"epoch": epoch + 1}
            if loss is not None:
                record["train_loss"] = sums[0] / steps_per_epoch
            if self.time_invariant:
                record["train_loss_permuted"] = sums[1] / steps_per_epoch
            if val_tensors is not None:
                record.update(self._validation_losses(val_tensors))
            history.append(record)
            bar.set_postfix({k: f"{v:.4f}" for k, v in record.items() if k != "epoch"})
        bar.close()
        self.network.eval()
        self.history_ = pd.DataFrame(history)
        return self

    @th.no_grad()
    def _validation_losses(self, tensors: dict[str, th.Tensor]) -> dict[str, float]:
        self.network.eval()
        generator = th.Generator(device=self.device)
        generator.manual_seed(self.seed + 1)
        was_invariant = self.time_invariant
        self.time_invariant = True  # always report how well a permuted memory predicts
        try:
            loss, loss_perm = self._losses(tensors, generator)
        finally:
            self.time_invariant = was_invariant
        assert loss is not None and loss_perm is not None
        return {"val_loss": loss.item(), "val_loss_permuted": loss_perm.item()}

    # ------------------------------------------------------------------ inference
    @th.no_grad()
    def memory(
        self, data: TrajectoryDataset, *, invariant_only: bool = False, batch_size: int = 2048
    ) -> np.ndarray:
        """
        Memories after every number of transitions.

        :param data: trajectories
        :param invariant_only: return only the time-invariant part (``invariant_size`` units)
        :param batch_size: trajectories per forward pass
        :return: float32 array (N, T+1, hidden_size); index t is the memory after t transitions,
            index 0 the zero initial memory. Past a trajectory's length the last memory is held.
        """
        check_is_fitted(self, "obs_mean_")
        self._check_data(data)
        self.network.eval()
        tensors = self._tensors(data)
        size = self.invariant_size if invariant_only else self.hidden_size
        out = np.empty((len(data), data.horizon + 1, size), dtype=np.float32)
        steps = th.arange(data.horizon + 1, device=self.device)
        for start in range(0, len(data), batch_size):
            batch = {k: v[start : start + batch_size] for k, v in tensors.items()}
            memory = self.network.memory(batch["obs"], batch["act"], batch["delta"])[..., :size]
            index = th.minimum(steps[None, :], batch["lengths"][:, None])
            memory = memory.gather(1, index[..., None].expand(-1, -1, size))
            out[start : start + len(memory)] = memory.cpu().numpy()
        return out

    def _encode_inputs(
        self, observations: Any, actions: Any, memory: Any
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor, tuple[int, ...]]:
        """Validate and normalise ``predict``'s inputs; returns (obs, act, memory, batch shape)."""
        obs = as_float_array(observations, "observations", last_dim=self.obs_dim)
        lead = obs.shape[:-1]
        mem = as_float_array(memory, "memory", last_dim=self.hidden_size)
        if mem.shape[:-1] != lead:
            raise ValueError(
                f"memory must have shape {(*lead, self.hidden_size)} to match observations "
                f"{obs.shape}, got {mem.shape}"
            )
        if isinstance(self.action_space, spaces.Discrete):
            act = np.asarray(actions)
            whole = act.dtype.kind in "iub" or (
                act.dtype.kind == "f" and bool(np.all(act == np.round(act)))
            )
            if not whole:
                raise ValueError(f"actions must be whole numbers for {self.action_space}")
            if act.shape != lead:
                raise ValueError(f"actions must have shape {lead} (Discrete), got {act.shape}")
            low, high = self.action_space.start, self.action_space.start + self.action_space.n
            if act.size and (act.min() < low or act.max() >= high):
                raise ValueError(f"actions must lie in [{low}, {high}) for {self.action_space}")
        else:
            act = as_float_array(
                actions, "actions", last_dim=cast(spaces.Box, self.action_space).shape[0]
            )
            if act.shape[:-1] != lead:
                raise ValueError(
                    f"actions must have shape {(*lead, act.shape[-1])}, got {act.shape}"
                )
        dev = self.device
        obs_t = (th.as_tensor(obs, device=dev) - th.as_tensor(self.obs_mean_, device=dev)) / (
            th.as_tensor(self.obs_std_, device=dev)
        )
        act_t = self.network.action_encoder(th.as_tensor(act, device=dev))
        return obs_t, act_t, th.as_tensor(mem, device=dev), lead

    @th.no_grad()
    def predict(self, observations: Any, actions: Any, memory: Any) -> np.ndarray:
        """
        Predict the next observations.

        :param observations: (..., obs_dim)
        :param actions: (...) integers for a Discrete space, else (..., act_dim)
        :param memory: (..., hidden_size), e.g. from :meth:`memory`
        :return: predicted next observations (..., obs_dim)
        """
        check_is_fitted(self, "obs_mean_")
        self.network.eval()
        obs_t, act_t, mem_t, lead = self._encode_inputs(observations, actions, memory)
        delta = self.network.decode(obs_t, act_t, mem_t)
        delta = delta * th.as_tensor(self.delta_std_, device=self.device) + th.as_tensor(
            self.delta_mean_, device=self.device
        )
        obs = np.asarray(observations, dtype=np.float32)
        return (obs + delta.cpu().numpy()).reshape(*lead, self.obs_dim)

    # ------------------------------------------------------------------ files
    def save(self, path: PathLike) -> None:
        """
        Save weights and settings to one safetensors file (JSON metadata, no pickle, atomic).

        :param path: destination file
        """
        check_is_fitted(self, "obs_mean_")
        arrays = {
            f"network.{k}": v.detach().cpu().numpy() for k, v in self.network.state_dict().items()
        }
        for name in ("obs_mean_", "obs_std_", "delta_mean_", "delta_std_"):
            arrays[f"normalisation.{name}"] = getattr(self, name)
        history = self.history_.to_dict(orient="list") if self.history_ is not None else None
        metadata = {
            "params": self.get_params(),
            "observation_space": space_to_dict(self.observation_space),
            "action_space": space_to_dict(self.action_space),
            "history": history,
            "sb3_hiddenparam_version": __version__,
        }
        save_archive(path, _ARCHIVE_KIND, arrays, metadata)

    @classmethod
    def load(cls, path: PathLike, device: th.device | str = "auto") -> TimeInvariantWorldModel:
        """
        Load a model saved by :meth:`save`; loading runs no code from the file.

        :param path: the file
        :param device: where to put the network
        :return: the fitted model
        """
        arrays, metadata = load_archive(path, _ARCHIVE_KIND)
        try:
            model = cls(
                cast(spaces.Box, space_from_dict(metadata["observation_space"])),
                space_from_dict(metadata["action_space"]),
                device=device,
                progress_bar=False,
                **metadata["params"],
            )
            state = {
                k[len("network.") :]: th.as_tensor(v)
                for k, v in arrays.items()
                if k.startswith("network.")
            }
            model.network.load_state_dict(state, strict=True)
            for name in ("obs_mean_", "obs_std_", "delta_mean_", "delta_std_"):
                value = arrays[f"normalisation.{name}"]
                if value.shape != (model.obs_dim,):
                    raise ValueError(f"normalisation {name} has shape {value.shape}")
                setattr(model, name, value)
        except (KeyError, TypeError, RuntimeError, ValueError) as error:
            raise ValueError(f"{path} does not hold a valid {_ARCHIVE_KIND}: {error}") from error
        history = metadata.get("history")
        model.history_ = pd.DataFrame(history) if history is not None else None
        model.network.eval()
        return model
