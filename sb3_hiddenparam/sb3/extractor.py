"""HiddenParamFeaturesExtractor: SB3 features from an observation and its hidden-parameter
features (the Dict observations of :class:`~sb3_hiddenparam.sb3.HiddenParamVecEnv`)."""

from __future__ import annotations

import os
from collections.abc import Sequence

import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import get_flattened_obs_dim
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from sb3_hiddenparam.common import check_choice, check_sizes
from sb3_hiddenparam.io import load_archive
from sb3_hiddenparam.sb3.layout import FEATURES_KEY, OBSERVATION_KEY

#: The activation names ``activation_fn`` accepts (a name, so that the kwargs stay JSON).
ACTIVATIONS: dict[str, type[nn.Module]] = {
    "tanh": nn.Tanh,
    "relu": nn.ReLU,
    "elu": nn.ELU,
    "leaky_relu": nn.LeakyReLU,
    "gelu": nn.GELU,
    "silu": nn.SiLU,
}


class FrozenLinear(nn.Module):
    """
    A linear layer whose weights never change: parameters with ``requires_grad=False``, and on
    purpose not an ``nn.Linear`` (SB3's ``init_weights``, which PPO's ``ortho_init`` applies to
    the features extractor, re-initialises every ``nn.Linear`` and ``nn.Conv2d`` it reaches;
    it leaves this layer alone).

    :param weight: (out_features, in_features)
    :param bias: (out_features,)
    """

    def __init__(self, weight: th.Tensor, bias: th.Tensor) -> None:
        super().__init__()
        self.weight = nn.Parameter(weight.detach().clone().float(), requires_grad=False)
        self.bias = nn.Parameter(bias.detach().clone().float(), requires_grad=False)

    def forward(self, x: th.Tensor) -> th.Tensor:
        return nn.functional.linear(x, self.weight, self.bias)

    def extra_repr(self) -> str:
        return f"in_features={self.weight.shape[1]}, out_features={self.weight.shape[0]}, frozen"


class FrozenEmbedder(nn.Module):
    """
    The embedding network of a saved :class:`~sb3_hiddenparam.LatentBisimEmbedder`, frozen:
    ``z = network(memory[..., :input_size]) * distance_scale``, as ``transform`` computes it.

    :param path: the embedder's archive (``LatentBisimEmbedder.save``); read as safetensors
        and JSON, no code from the file runs
    """

    distance_scale: th.Tensor

    def __init__(self, path: str | os.PathLike[str]) -> None:
        super().__init__()
        arrays, metadata = load_archive(path, "LatentBisimEmbedder")
        try:
            n_layers = len(metadata["params"]["hidden_sizes"]) + 1
            linears = [
                FrozenLinear(
                    th.as_tensor(arrays[f"network.{2 * index}.weight"]),
                    th.as_tensor(arrays[f"network.{2 * index}.bias"]),
                )
                for index in range(n_layers)
            ]
            scale = float(metadata["distance_scale"])
        except (KeyError, TypeError, ValueError) as error:
            raise ValueError(
                f"{path} does not hold a valid LatentBisimEmbedder: {error}"
            ) from error
        layers: list[nn.Module] = []
        for linear in linears:
            layers += [linear, nn.ReLU()]
        self.network = nn.Sequential(*layers[:-1])  # as the embedder's: ReLU between layers
        self.input_size = int(linears[0].weight.shape[1])
        self.embedding_dim = int(linears[-1].weight.shape[0])
        self.register_buffer("distance_scale", th.tensor(scale, dtype=th.float32))
        #: the digest of the world model the embedder was fitted on
        self.world_model_digest: str | None = metadata.get("world_model_digest")

    def forward(self, memory: th.Tensor) -> th.Tensor:
        return self.network(memory[..., : self.input_size]) * self.distance_scale


class HiddenParamFeaturesExtractor(BaseFeaturesExtractor):
    """
    Features for a policy from the Dict observations of
    :class:`~sb3_hiddenparam.sb3.HiddenParamVecEnv` (``observation_layout="dict"``): the
    observation (key ``observation_key``) flattened, concatenated with the hidden-parameter
    features (key ``features_key``) passed through a small MLP (``features_net_arch``; each
    layer ``Linear`` + activation, as in SB3's ``MlpExtractor``; ``()``: the features as they
    are). ``features_dim`` is the observation size plus the MLP's last size (or the features'
    size).

    Use it through ``policy_kwargs``::

        PPO("MultiInputPolicy", venv, policy_kwargs=dict(
            features_extractor_class=HiddenParamFeaturesExtractor,
            features_extractor_kwargs=dict(features_net_arch=(64,)),
        ))

    The keyword arguments are JSON values (sizes, key names, an activation *name*, a path), so
    ``model.save`` and ``PPO.load`` round-trip without ``custom_objects`` (the class itself is
    imported by name). With ``share_features_extractor=False`` the actor and the critic each
    get their own copy.

    PPO's and A2C's ``ortho_init`` (on by default) re-initialises, with gain sqrt(2), every
    ``nn.Linear`` of the features extractor once the policy is built: here that is the fresh
    features MLP, which holds no trained weights, so it is harmless (it is SB3's usual
    initialisation). A pretrained embedder (``embedder_path``) is never touched by it: its layers
    are :class:`FrozenLinear` (frozen parameters, not ``nn.Linear``).

    ``embedder_path`` (optional): the extractor holds the embedding network of a saved
    :class:`~sb3_hiddenparam.LatentBisimEmbedder`, frozen (``requires_grad=False``; the
    optimizer gets no gradient for it, so it never changes) and the features it reads are then
    world-model memories (``HiddenParamVecEnv(..., features="time_invariant_memory")``, or
    ``"memory"``: the first ``input_size`` units are used), embedded inside the policy, on the
    policy's device, as ``embedder.transform`` would. Its weights are part of the policy's
    ``state_dict`` (so in ``model.save``'s zip); ``PPO.load`` rebuilds the extractor from the
    kwargs, so the archive must still be at ``embedder_path`` then (its weights are then
    replaced by the saved, identical ones).

    :param observation_space: a Dict space with the keys ``observation_key`` and
        ``features_key``, as ``HiddenParamVecEnv(observation_layout="dict")`` makes it
    :param features_net_arch: hidden-layer sizes of the MLP applied to the features (``()``:
        identity)
    :param activation_fn: name of the MLP's activation, one of :data:`ACTIVATIONS`
        (``"tanh"``, SB3's default for PPO, ``"relu"``, ...)
    :param observation_key: the key of the env's observation
    :param features_key: the key of the hidden-parameter features
    :param embedder_path: an embedder archive to embed memory features inside the policy
        (default ``None``: the features are used as the wrapper gives them)
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        features_net_arch: Sequence[int] = (64,),
        activation_fn: str = "tanh",
        observation_key: str = OBSERVATION_KEY,
        features_key: str = FEATURES_KEY,
        embedder_path: str | None = None,
    ) -> None:
        super().__init__(observation_space, features_dim=1)
        if not isinstance(observation_space, spaces.Dict):
            raise TypeError(
                "HiddenParamFeaturesExtractor needs a Dict observation space with the keys "
                f"{observation_key!r} and {features_key!r}, got {observation_space}; wrap the "
                "env in HiddenParamVecEnv(..., observation_layout='dict') and use "
                "'MultiInputPolicy' (with observation_layout='flat', use 'MlpPolicy' and no "
                "features extractor)"
            )
        missing = [k for k in (observation_key, features_key) if k not in observation_space.spaces]
        if missing:
            raise ValueError(
                f"the observation space has no key {missing[0]!r}: it has "
                f"{sorted(observation_space.spaces)}, expected {observation_key!r} and "
                f"{features_key!r}; set observation_key and features_key to the wrapper's keys"
            )
        self.features_net_arch = check_sizes(features_net_arch, "features_net_arch")
        self.activation_fn = check_choice(activation_fn, "activation_fn", tuple(ACTIVATIONS))
        self.observation_key = observation_key
        self.features_key = features_key
        self.flatten = nn.Flatten()
        observation_dim = get_flattened_obs_dim(observation_space.spaces[observation_key])
        features_space = observation_space.spaces[features_key]
        if not isinstance(features_space, spaces.Box) or len(features_space.shape) != 1:
            raise TypeError(
                f"observation_space[{features_key!r}] must be a 1-D Box of features, got "
                f"{features_space}"
            )
        input_dim = int(features_space.shape[0])
        self.embedder: FrozenEmbedder | None = None
        if embedder_path is not None:
            if not isinstance(embedder_path, (str, os.PathLike)):
                raise TypeError(
                    "embedder_path must be the path (a str) of a LatentBisimEmbedder archive, "
                    f"got {type(embedder_path).__name__}; pass the path, not the embedder, so "
                    "that the kwargs stay JSON"
                )
            self.embedder = FrozenEmbedder(embedder_path)
            if input_dim < self.embedder.input_size:
                raise ValueError(
                    f"the embedder at {embedder_path} reads {self.embedder.input_size} memory "
                    f"units, but observation_space[{features_key!r}] has {input_dim}: wrap the "
                    "env with HiddenParamVecEnv(..., features='time_invariant_memory') of the "
                    "world model the embedder was fitted on"
                )
            input_dim = self.embedder.embedding_dim
        activation = ACTIVATIONS[self.activation_fn]
        layers: list[nn.Module] = []
        last = input_dim
        for size in self.features_net_arch:
            layers += [nn.Linear(last, size), activation()]
            last = size
        self.features_net = nn.Sequential(*layers)  # empty: identity
        self._features_dim = int(observation_dim + last)

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        features = self.flatten(observations[self.features_key])
        if self.embedder is not None:
            features = self.embedder(features)
        return th.cat(
            [self.flatten(observations[self.observation_key]), self.features_net(features)],
            dim=1,
        )
