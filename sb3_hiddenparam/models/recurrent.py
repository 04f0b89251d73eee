"""RecurrentWorldModel: the paper's GRU world model; TimeInvariantWorldModel: with its
time-invariant memory."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd
import torch as th
from gymnasium import spaces
from tqdm.auto import tqdm

from sb3_hiddenparam.common import (
    as_float_array,
    check_bool,
    check_choice,
    check_float,
    check_int,
    check_sizes,
)
from sb3_hiddenparam.data.dataset import TrajectoryDataset, collection_facts
from sb3_hiddenparam.data.sources import BufferSource
from sb3_hiddenparam.models.base import derived_signature
from sb3_hiddenparam.models.checkpoint import FitState, load_checkpoint, save_checkpoint
from sb3_hiddenparam.models.online_memory import OnlineMemoryMixin, saved_train_horizon
from sb3_hiddenparam.models.torch_layers import WorldModelNetwork
from sb3_hiddenparam.models.transition import TransitionModel
from sb3_hiddenparam.type_aliases import PathLike

_MEMORY_INPUTS = ("transition", "state_action")


class RecurrentWorldModel(TransitionModel, OnlineMemoryMixin):
    """
    The paper's GRU world model: an MLP encoder and decoder and a skip connection around the
    GRU (the decoder sees the state and action directly). It predicts the normalised state
    change ``(s_{t+1} - s_t - mean) / std`` with an L1 loss. By default it is trained as the
    paper's **baseline** (``time_invariant=False``), the memory of the current step only;
    :class:`TimeInvariantWorldModel` is the same model with ``time_invariant=True`` by default.

    ``time_invariant=True`` adds the permuted-memory loss: each prediction is made a second
    time with the memory of another time step of the same trajectory, ``h_{p(t)}`` for a random
    permutation ``p``, so that only information that holds for the whole trajectory (the
    hidden parameters) pays to keep. ``invariant_size=k`` is the paper's alternative: only the
    first ``k`` memory units are permuted (time-invariant), the rest are a regular memory.
    ``ordinary_loss_weight`` weighs the loss with the memory of the right time step against the
    permuted one: 1 is the paper's sum; 0 trains on permuted memories only, so that the memory
    cannot keep transient information that helps the next prediction (such as the last state
    change) at all.

    Like SB3's models, the constructor builds the network (seeded initial weights) when it is
    given the spaces; without them (``RecurrentWorldModel()``) ``fit`` takes them from the data
    it is given (a dataset, an SB3 buffer or an SB3 algorithm) and builds it, as scikit-learn
    infers ``n_features_in_``. ``fit`` learns the weights and the normalisation (attributes
    ending in ``_``), each time from the initial weights, and returns ``self``; it can
    checkpoint and resume (``checkpoint_path``, ``resume_from``). :meth:`get_params` returns
    every argument below as given, :meth:`set_params` rebuilds the model (unfitted) with new
    ones, and ``sklearn.base.clone`` gives an unfitted copy.

    :param observation_space: a 1-D Box (default ``None``: the training data's; given, it is
        checked against the data)
    :param action_space: a Discrete or 1-D Box (default ``None``: the training data's)
    :param hidden_size: GRU memory size
    :param time_invariant: add the permuted-memory loss
    :param invariant_size: size of the time-invariant part of the memory (default ``None``: all
        of it; the attribute ``invariant_size`` holds the resolved size, ``get_params`` the
        argument)
    :param ordinary_loss_weight: weight of the loss with the true (unpermuted) memory; the
        permuted loss has weight 1 (the paper: 1; 0: permuted memories only; the history then
        has no ``train_loss``, which is not computed, but ``val_loss`` as always)
    :param memory_input: what the GRU reads at step t: ``"transition"`` (s_t, a_t, s_{t+1} -
        s_t), so that memory index t summarises exactly t transitions, or ``"state_action"``
        (s_t, a_t), the paper's literal equations
    :param encoder_sizes: hidden layers of the encoder MLP
    :param decoder_sizes: hidden layers of the decoder MLP (at least one)
    :param embed_size: encoder output (GRU input) size
    :param learning_rate: Adam learning rate (cosine-decayed to 0 over training)
    :param batch_size: trajectories per gradient step
    :param n_epochs: passes over the training trajectories (with ``patience``: at most)
    :param patience: stop early, after this many epochs without a new lowest validation loss
        (the loss the model trains for: with a permuted memory for the time-invariant model,
        ``val_loss_permuted``; else ``val_loss``), and keep the weights of that lowest epoch
        (``best_epoch_``); default ``None``: all ``n_epochs``. The learning-rate schedule
        still spans ``n_epochs``
    :param validation_fraction: share of trajectories held out for the validation loss
    :param max_grad_norm: gradient clipping
    :param device: ``"auto"``, ``"cpu"``, ``"cuda"`` or a ``torch.device``, resolved by SB3's
        ``get_device`` (the attribute holds the resolved ``torch.device``)
    :param precision: the arithmetic of the training passes: ``"float32"``, ``"bfloat16"``
        (mixed precision: the decoder's training passes under ``torch.autocast``; the memory,
        the weights, the gradients' steps and the validation losses in float32) or ``"auto"``
        (bfloat16 on a CPU that computes it natively, with AVX512-BF16 or AMX; else float32,
        on CUDA too). Prediction and the memories are always float32
    :param seed: seed of the initial weights, the batches and the permutations
    :param progress_bar: show a tqdm bar during ``fit``
    """

    _archive_kind = "RecurrentWorldModel"
    _read_kinds = ("TimeInvariantWorldModel",)
    _fitted_attributes = (
        "obs_mean_",
        "obs_std_",
        "delta_mean_",
        "delta_std_",
        "history_",
        "data_metadata_",
        "train_horizon_",
        "best_epoch_",
    )
    network: WorldModelNetwork

    def __init__(
        self,
        observation_space: spaces.Box | None = None,
        action_space: spaces.Space | None = None,
        *,
        hidden_size: int = 32,
        time_invariant: bool = False,
        invariant_size: int | None = None,
        ordinary_loss_weight: float = 1.0,
        memory_input: str = "transition",
        encoder_sizes: Sequence[int] = (64,),
        decoder_sizes: Sequence[int] = (64, 64),
        embed_size: int = 64,
        learning_rate: float = 3e-3,
        batch_size: int = 256,
        n_epochs: int = 60,
        patience: int | None = None,
        validation_fraction: float = 0.1,
        max_grad_norm: float = 10.0,
        device: th.device | str = "auto",
        precision: str = "float32",
        seed: int = 0,
        progress_bar: bool = True,
    ) -> None:
        self._init_transition(locals())
        if patience is not None:
            check_int(patience, "patience", low=1)
        self._arguments["patience"] = patience
        self.patience = patience
        #: the epoch whose weights the model keeps (the last one without ``patience``)
        self.best_epoch_: int | None = None
        self.hidden_size = check_int(hidden_size, "hidden_size", low=1)
        self.time_invariant = check_bool(time_invariant, "time_invariant")
        if invariant_size is not None:
            check_int(invariant_size, "invariant_size", low=1)
            if invariant_size > self.hidden_size:
                raise ValueError(
                    f"invariant_size must lie in [1, hidden_size={self.hidden_size}], got "
                    f"{invariant_size}"
                )
        self._arguments["invariant_size"] = invariant_size
        self.invariant_size = int(invariant_size or self.hidden_size)
        self.ordinary_loss_weight = check_float(
            ordinary_loss_weight, "ordinary_loss_weight", low=0.0
        )
        if not self.time_invariant and self.ordinary_loss_weight == 0:
            raise ValueError(
                "ordinary_loss_weight=0 leaves a baseline model (time_invariant=False) nothing to "
                "train on; use a positive weight"
            )
        self.memory_input = check_choice(memory_input, "memory_input", _MEMORY_INPUTS)
        self.encoder_sizes = check_sizes(encoder_sizes, "encoder_sizes")
        self.embed_size = check_int(embed_size, "embed_size", low=1)
        #: the longest training trajectory (transitions): where the online memory is held
        #: (``memory_step(..., steps=...)``)
        self.train_horizon_: int | None = None
        self._build_when_ready()

    def _build_network(self) -> WorldModelNetwork:
        return WorldModelNetwork(
            self.obs_dim,
            self.action_space,
            self.hidden_size,
            self.encoder_sizes,
            self.decoder_sizes,
            self.embed_size,
            self.memory_input,
        )

    # ------------------------------------------------------------------ tensors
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
    def fit(
        self,
        data: TrajectoryDataset | BufferSource,
        *,
        checkpoint_path: PathLike | None = None,
        checkpoint_every: int = 1,
        resume_from: PathLike | None = None,
        **buffer_options: Any,
    ) -> RecurrentWorldModel:
        """
        Train on ``data`` (a held-out share gives the validation loss in ``history_``).

        ``data`` may be an SB3 buffer or algorithm: it is read by
        :meth:`TrajectoryDataset.from_buffer` with this model's observation space (if it was
        given one; else the buffer's, which becomes the model's) and
        ``buffer_options`` (episodes split per env, raw observations, the env's actions, the
        features of ``HiddenParamVecEnv`` stripped)::

            world_model.fit(sac)  # its replay buffer
            world_model.fit(ppo)  # its rollout buffer, un-normalised by its VecNormalize
            world_model.fit(sac.replay_buffer, scaled_actions=True, horizon=50)
            world_model.fit(ppo.rollout_buffer, vec_normalize=ppo.get_vec_normalize_env())

        With ``checkpoint_path``, the fit is saved there (atomically) every
        ``checkpoint_every`` epochs and after the last one: weights, normalisation, optimizer
        and learning-rate-schedule state, both random generators, the history and the epoch.
        ``resume_from`` continues such a fit: the result is the same, bit for bit on the same
        device and thread count, as a fit that was never interrupted. The checkpoint must come
        from a model with the same settings (``n_epochs`` included) fitting the same data;
        ``resume_from`` and ``checkpoint_path`` may be the same file.

        :param data: training trajectories: a :class:`TrajectoryDataset`, an SB3
            ``ReplayBuffer``, ``DictReplayBuffer``, ``RolloutBuffer`` or ``DictRolloutBuffer``,
            or an SB3 algorithm (its buffer)
        :param checkpoint_path: where to save checkpoints (default: no checkpoints)
        :param checkpoint_every: epochs between checkpoints
        :param resume_from: a checkpoint written by an earlier fit, to continue from
        :param buffer_options: for a buffer or an algorithm, the options of
            :meth:`TrajectoryDataset.from_buffer` (``vec_normalize``, ``normalized``,
            ``observation_key``, ``strip_features``, ``scaled_actions``, ``horizon``,
            ``min_length``, ``complete_episodes``, ``metadata``)
        :return: self
        :raises ValueError: if the checkpoint is from another model configuration or other data
        """
        data = self._training_data(data, f"{type(self).__name__}.fit", buffer_options)
        checkpoint_every = check_int(checkpoint_every, "checkpoint_every", low=1)
        with self._fitting():
            self._fit(data, checkpoint_path, checkpoint_every, resume_from)
        return self

    def _fit(
        self,
        data: TrajectoryDataset,
        checkpoint_path: PathLike | None,
        checkpoint_every: int,
        resume_from: PathLike | None,
    ) -> None:
        """The body of :meth:`fit` (arguments checked; the network at its initial weights)."""
        train, val = self._validation_split(data, self.seed)
        self._fit_normalisation(train)
        steps_per_epoch = max(1, math.ceil(len(train) / self.batch_size))
        optimizer = th.optim.Adam(self.network.parameters(), lr=self.learning_rate)
        total_steps = max(steps_per_epoch * self.n_epochs, 1)
        state = FitState(
            optimizer,
            th.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=total_steps),
            np.random.default_rng(self.seed),
            th.Generator(device=self.device).manual_seed(self.seed),
        )
        use_files = checkpoint_path is not None or resume_from is not None
        digest = data.digest() if use_files else ""
        if resume_from is not None:
            load_checkpoint(resume_from, self, state, digest)
        tensors = self._tensors(train)
        val_tensors = self._tensors(val) if val is not None else None
        label = "time-invariant" if self.time_invariant else "baseline"
        bar = tqdm(
            range(state.epoch, self.n_epochs),
            initial=state.epoch,
            total=self.n_epochs,
            desc=f"fit {label} world model",
            unit="epoch",
            disable=not self.progress_bar,
            position=self._progress_position,
            leave=True,
        )
        monitored = "val_loss_permuted" if self.time_invariant else "val_loss"
        for epoch in bar:
            if state.stopped:
                break
            record: dict[str, Any] = {"epoch": epoch + 1}
            record.update(self._train_epoch(tensors, state, steps_per_epoch))
            if val_tensors is not None:
                record.update(self._validation_losses(val_tensors))
            state.history.append(record)
            state.epoch = epoch + 1
            bar.set_postfix({k: f"{v:.4f}" for k, v in record.items() if k != "epoch"})
            if self.patience is not None and val_tensors is not None:
                if record[monitored] < state.best_loss:
                    state.best_loss, state.best_epoch = record[monitored], state.epoch
                    state.best_weights = {k: v.copy() for k, v in self._network_arrays().items()}
                state.stopped = state.epoch - state.best_epoch >= self.patience
            if checkpoint_path is not None and (
                state.epoch % checkpoint_every == 0 or state.epoch == self.n_epochs or state.stopped
            ):
                save_checkpoint(checkpoint_path, self, state, digest)
        bar.close()
        self.best_epoch_ = state.epoch
        if state.best_weights is not None:  # early stopping: the lowest validation loss's
            self._load_network_arrays(state.best_weights)
            self.best_epoch_ = state.best_epoch
        self.network.eval()
        self.history_ = pd.DataFrame(state.history)
        self.data_metadata_ = {**collection_facts(data.metadata), "digest": digest or data.digest()}
        self.train_horizon_ = int(train.lengths.max())

    def _train_epoch(
        self, tensors: dict[str, th.Tensor], state: FitState, steps_per_epoch: int
    ) -> dict[str, float]:
        """One pass over the training trajectories in a random order; the mean losses."""
        self.network.train()
        n = len(tensors["lengths"])
        order = th.as_tensor(state.rng.permutation(n), device=self.device)
        # summed on the device in float64 (as NumPy summed the .item() values): no host sync
        # inside the epoch, the same sums
        sums = th.zeros(2, dtype=th.float64, device=self.device)
        zero = th.zeros((), dtype=th.float64, device=self.device)
        for step in range(steps_per_epoch):
            rows = order[step * self.batch_size : (step + 1) * self.batch_size]
            batch = {key: value[rows] for key, value in tensors.items()}
            with self._training_precision():
                loss, loss_perm = self._losses(batch, state.generator)
            if loss is None or loss_perm is None:
                total = loss_perm if loss is None else loss
            else:  # the paper's sum for weight 1 (multiplying by 1.0 is exact)
                total = self.ordinary_loss_weight * loss + loss_perm
            assert total is not None
            state.optimizer.zero_grad(set_to_none=True)
            total.backward()
            th.nn.utils.clip_grad_norm_(self.network.parameters(), self.max_grad_norm)
            state.optimizer.step()
            state.scheduler.step()
            sums += th.stack(
                [zero if x is None else x.detach().double() for x in (loss, loss_perm)]
            )
        sums_ = sums.cpu().numpy()
        record = {}
        if self.ordinary_loss_weight > 0:  # with weight 0 it is not computed in training
            record["train_loss"] = float(sums_[0] / steps_per_epoch)
        if self.time_invariant:
            record["train_loss_permuted"] = float(sums_[1] / steps_per_epoch)
        return record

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
        self._check_is_fitted()
        self._check_data(data)
        invariant_only = check_bool(invariant_only, "invariant_only")
        batch_size = check_int(batch_size, "batch_size", low=1)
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

    def _check_inputs(
        self, observations: Any, actions: Any, memory: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[int, ...]]:
        """
        Validate observations, actions and memories of one batch (any leading shape, the same
        for all three), with errors that name the field and the expected and actual shapes.

        :return: (observations float32, actions, memory float32, leading shape)
        """
        obs = as_float_array(observations, "observations", last_dim=self.obs_dim)
        lead = obs.shape[:-1]
        mem = self._check_memory(memory, obs, "observations")
        act = self._check_actions(actions, lead)
        return obs, act, mem, lead

    def _check_memory(self, memory: Any, obs: np.ndarray, name: str) -> np.ndarray:
        """Validate memories for the observations ``obs`` (argument ``name``): float32
        ``(*obs.shape[:-1], hidden_size)``."""
        mem = as_float_array(memory, "memory", last_dim=self.hidden_size)
        if mem.shape[:-1] != obs.shape[:-1]:
            raise ValueError(
                f"memory must have shape {(*obs.shape[:-1], self.hidden_size)} to match {name} "
                f"{obs.shape}, got {mem.shape}"
            )
        return mem

    def _encode_inputs(
        self, observations: Any, actions: Any, memory: Any
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor, tuple[int, ...]]:
        """Validate and normalise ``predict``'s inputs; returns (obs, act, memory, batch shape)."""
        obs, act, mem, lead = self._check_inputs(observations, actions, memory)
        obs_t, act_t = self._encode_transition_inputs(obs, act)
        return obs_t, act_t, th.as_tensor(mem, device=self.device), lead

    @th.no_grad()
    def predict(self, observations: Any, actions: Any, memory: Any) -> np.ndarray:
        """
        Predict the next observations.

        :param observations: (..., obs_dim)
        :param actions: (...) integers for a Discrete space, else (..., act_dim)
        :param memory: (..., hidden_size), e.g. from :meth:`memory`
        :return: predicted next observations (..., obs_dim)
        """
        self._check_is_fitted()
        self.network.eval()
        obs_t, act_t, mem_t, lead = self._encode_inputs(observations, actions, memory)
        delta = self.network.decode(obs_t, act_t, mem_t)
        delta = delta * th.as_tensor(self.delta_std_, device=self.device) + th.as_tensor(
            self.delta_mean_, device=self.device
        )
        obs = np.asarray(observations, dtype=np.float32)
        return (obs + delta.cpu().numpy()).reshape(*lead, self.obs_dim)

    @th.no_grad()
    def imagine(self, initial_observations: Any, actions: Any, memory: Any) -> np.ndarray:
        """
        Roll the model forward on its own predictions: an "imagined" trajectory per row.

        From ``initial_observations``, each step predicts the next observation (as
        :meth:`predict`) from the previous *prediction*, the next action and ``memory``, which
        is held fixed. Holding it is the point: in a time-invariant model the memory carries
        the hidden parameter and nothing else worth keeping (the permuted-memory loss makes any
        step's memory serve every step), so a fixed memory means "a system with this
        parameter", and changing it changes the parameter the rollout imagines. A baseline
        model (``time_invariant=False``) was trained with the memory of the current step, which
        may also hold transient information (recent state changes); a fixed memory then holds
        that stale information too, so its imagined trajectories are a weaker test of what the
        memory knows about the parameter. Rows are independent (one batched forward pass per
        step).

        :param initial_observations: (..., obs_dim), the observations at step 0
        :param actions: (..., T) integers for a Discrete space, else (..., T, act_dim); each
            action must lie in the action space
        :param memory: (..., hidden_size), e.g. from :meth:`memory`, held for every step
        :return: float32 (..., T+1, obs_dim); index 0 is ``initial_observations``, index t the
            observation imagined after t actions
        """
        self._check_is_fitted()
        obs = as_float_array(initial_observations, "initial_observations", last_dim=self.obs_dim)
        lead = obs.shape[:-1]
        mem = self._check_memory(memory, obs, "initial_observations")
        act = self._check_action_sequence(actions, lead)
        horizon = act.shape[len(lead)]
        batch = int(np.prod(lead, dtype=np.int64))
        out = np.empty((batch, horizon + 1, self.obs_dim), dtype=np.float32)
        out[:, 0] = obs.reshape(batch, self.obs_dim)
        if horizon == 0 or batch == 0:
            return out.reshape(*lead, horizon + 1, self.obs_dim)
        self.network.eval()
        dev = self.device
        act_flat = np.array(act.reshape(batch, horizon, *act.shape[len(lead) + 1 :]))
        act_t = self.network.action_encoder(th.as_tensor(act_flat, device=dev))
        mem_t = th.as_tensor(mem.reshape(batch, self.hidden_size), device=dev)
        obs_mean = th.as_tensor(self.obs_mean_, device=dev)
        obs_std = th.as_tensor(self.obs_std_, device=dev)
        delta_mean = th.as_tensor(self.delta_mean_, device=dev)
        delta_std = th.as_tensor(self.delta_std_, device=dev)
        for t in range(horizon):
            current = out[:, t]
            obs_t = (th.as_tensor(current, device=dev) - obs_mean) / obs_std
            delta = self.network.decode(obs_t, act_t[:, t], mem_t) * delta_std + delta_mean
            out[:, t + 1] = current + delta.cpu().numpy()
        return out.reshape(*lead, horizon + 1, self.obs_dim)

    # ------------------------------------------------------------------ files
    def _archive_metadata(self) -> dict[str, Any]:
        return {
            **super()._archive_metadata(),
            "train_horizon": self.train_horizon_,
            "best_epoch": self.best_epoch_,
        }

    def _restore(self, arrays: Mapping[str, np.ndarray], metadata: Mapping[str, Any]) -> None:
        super()._restore(arrays, metadata)
        self.train_horizon_ = saved_train_horizon(metadata)
        best = metadata.get("best_epoch")  # archives before early stopping: the last epoch
        if best is None and self.history_ is not None:
            best = len(self.history_)
        self.best_epoch_ = None if best is None else int(best)


class TimeInvariantWorldModel(RecurrentWorldModel):
    """
    :class:`RecurrentWorldModel` trained with the paper's permuted-memory loss by default
    (``time_invariant=True``): its memory is trained to serve every step of its trajectory,
    so it keeps what holds for the whole trajectory, the hidden parameters. Every argument and
    method is :class:`RecurrentWorldModel`'s; ``TimeInvariantWorldModel(time_invariant=False)``
    is the baseline, as ``RecurrentWorldModel()`` is. Archives of either class load with
    either.

    :param observation_space: a 1-D Box (default ``None``: the training data's)
    :param action_space: a Discrete or 1-D Box (default ``None``: the training data's)
    :param time_invariant: add the permuted-memory loss (default ``True``)
    :param kwargs: the other arguments of :class:`RecurrentWorldModel`, with its defaults
    """

    _archive_kind = "TimeInvariantWorldModel"
    _read_kinds = ("RecurrentWorldModel",)

    def __init__(
        self,
        observation_space: spaces.Box | None = None,
        action_space: spaces.Space | None = None,
        *,
        time_invariant: bool = True,
        **kwargs: Any,
    ) -> None:
        super().__init__(observation_space, action_space, time_invariant=time_invariant, **kwargs)


# RecurrentWorldModel's full signature with time_invariant=True: what get_params, clone and
# the docs read
TimeInvariantWorldModel.__init__.__signature__ = derived_signature(  # type: ignore[attr-defined]
    RecurrentWorldModel.__init__, defaults={"time_invariant": True}
)
