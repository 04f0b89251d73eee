"""Network building blocks: MLPs, action encoding, the GRU and MLP world-model networks."""

from __future__ import annotations

from collections.abc import Sequence
from typing import cast

import torch as th
from gymnasium import spaces
from torch import nn


def build_mlp(
    input_dim: int, output_dim: int, hidden_sizes: Sequence[int], activation: type[nn.Module]
) -> nn.Sequential:
    """
    A plain MLP: ``Linear`` + activation per hidden layer, a linear output layer.

    Unlike SB3's ``create_mlp``, which returns the list of modules, this returns them as one
    ``nn.Sequential`` (the same layers in the same order).

    :param input_dim: input size
    :param output_dim: output size
    :param hidden_sizes: sizes of the hidden layers
    :param activation: activation class, e.g. ``nn.ReLU``
    :return: the network
    """
    layers: list[nn.Module] = []
    last = input_dim
    for size in hidden_sizes:
        layers += [nn.Linear(last, size), activation()]
        last = size
    layers.append(nn.Linear(last, output_dim))
    return nn.Sequential(*layers)


def action_dim(action_space: spaces.Space) -> int:
    """Size of the encoded action: ``n`` (one-hot) for ``Discrete``, the Box size otherwise."""
    if isinstance(action_space, spaces.Discrete):
        return int(action_space.n)
    return int(cast(spaces.Box, action_space).shape[0])


class ActionEncoder(nn.Module):
    """
    One-hot encodes ``Discrete`` actions; rescales bounded ``Box`` actions to [-1, 1].

    :param action_space: the action space
    """

    center: th.Tensor
    scale: th.Tensor

    def __init__(self, action_space: spaces.Space) -> None:
        super().__init__()
        self.discrete = isinstance(action_space, spaces.Discrete)
        if isinstance(action_space, spaces.Discrete):
            self.n = int(action_space.n)
            self.start = int(action_space.start)
            center = th.zeros(1)
            scale = th.ones(1)
        else:
            box = cast(spaces.Box, action_space)
            low = th.as_tensor(box.low, dtype=th.float32)
            high = th.as_tensor(box.high, dtype=th.float32)
            bounded = th.isfinite(low) & th.isfinite(high) & (high > low)
            center = th.where(bounded, (high + low) / 2, th.zeros_like(low))
            scale = th.where(bounded, (high - low) / 2, th.ones_like(low))
        self.register_buffer("center", center, persistent=False)
        self.register_buffer("scale", scale, persistent=False)

    def forward(self, actions: th.Tensor) -> th.Tensor:
        if self.discrete:
            return nn.functional.one_hot(actions.long() - self.start, self.n).float()
        return (actions.float() - self.center) / self.scale


class WorldModelNetwork(nn.Module):
    """
    The GRU world model: an MLP encoder feeds a GRU, an MLP decoder predicts the normalised
    state change from the memory and, through the skip connection, the state and action.

    With ``memory_input="transition"`` the GRU reads each observed transition
    ``(s_t, a_t, s_{t+1} - s_t)``, so ``h_t`` summarises exactly the first ``t`` transitions;
    with ``"state_action"`` it reads ``(s_t, a_t)`` as in the paper's equations.

    :param obs_dim: observation size
    :param action_space: the action space
    :param hidden_size: GRU memory size
    :param encoder_sizes: hidden layers of the encoder
    :param decoder_sizes: hidden layers of the decoder
    :param embed_size: encoder output size (GRU input size)
    :param memory_input: ``"transition"`` or ``"state_action"``
    """

    def __init__(
        self,
        obs_dim: int,
        action_space: spaces.Space,
        hidden_size: int,
        encoder_sizes: Sequence[int],
        decoder_sizes: Sequence[int],
        embed_size: int,
        memory_input: str,
    ) -> None:
        super().__init__()
        self.memory_input = memory_input
        self.action_encoder = ActionEncoder(action_space)
        act_dim = action_dim(action_space)
        enc_in = obs_dim + act_dim + (obs_dim if memory_input == "transition" else 0)
        self.encoder = nn.Sequential(
            build_mlp(enc_in, embed_size, encoder_sizes, nn.ReLU), nn.ReLU()
        )
        self.gru = nn.GRU(embed_size, hidden_size, batch_first=True)
        if not decoder_sizes:
            raise ValueError("decoder_sizes must name at least one hidden layer")
        # The decoder's first layer is split into a memory part and a state-action part (the
        # skip connection), so the memory projection can be computed once per time step and
        # gathered for the permuted-memory loss.
        first = int(decoder_sizes[0])
        self.decoder_memory = nn.Linear(hidden_size, first, bias=False)
        self.decoder_input = nn.Linear(obs_dim + act_dim, first)
        self.decoder_rest = nn.Sequential(
            nn.ReLU(), build_mlp(first, obs_dim, decoder_sizes[1:], nn.ReLU)
        )

    def memory(self, obs: th.Tensor, act: th.Tensor, delta: th.Tensor) -> th.Tensor:
        """
        Memories for whole sequences in one GRU call.

        :param obs: normalised observations (B, T, obs_dim) (the first T)
        :param act: encoded actions (B, T, act_dim)
        :param delta: normalised state changes (B, T, obs_dim)
        :return: memories (B, T+1, hidden_size); index 0 is the zero initial memory
        """
        parts = [obs, act, delta] if self.memory_input == "transition" else [obs, act]
        # always float32, also under a bfloat16 autocast (``precision``): the GRU's small
        # products gained nothing in bfloat16, and the memories stay those of prediction
        with th.autocast(device_type=obs.device.type, enabled=False):
            outputs, _ = self.gru(self.encoder(th.cat(parts, dim=-1).float()))
        return th.cat([outputs.new_zeros(outputs.shape[0], 1, outputs.shape[2]), outputs], dim=1)

    def project_memory(self, memory: th.Tensor, units: slice = slice(None)) -> th.Tensor:
        """
        The decoder's first-layer contribution of (some units of) the memory.

        :param memory: memories (..., n_units) holding the units ``units`` of the full memory
        :param units: which memory units ``memory`` holds (default: all)
        :return: (..., decoder_sizes[0])
        """
        return nn.functional.linear(memory, self.decoder_memory.weight[:, units])

    def project_input(self, obs: th.Tensor, act: th.Tensor) -> th.Tensor:
        """The decoder's first-layer contribution (with bias) of the state and action."""
        return self.decoder_input(th.cat([obs, act], dim=-1))

    def decode_projected(self, projected: th.Tensor) -> th.Tensor:
        """Finish decoding from the summed first-layer projections."""
        return self.decoder_rest(projected)

    def decode(self, obs: th.Tensor, act: th.Tensor, memory: th.Tensor) -> th.Tensor:
        """
        Predicted normalised state change.

        :param obs: normalised observations (..., obs_dim)
        :param act: encoded actions (..., act_dim)
        :param memory: memories (..., hidden_size)
        :return: (..., obs_dim)
        """
        return self.decoder_rest(self.decoder_memory(memory) + self.project_input(obs, act))


class MLPNetwork(nn.Module):
    """
    The decoder of :class:`WorldModelNetwork` without its memory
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
