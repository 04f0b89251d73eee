"""RMA-style supervised adaptation (Kumar et al., 2021): phase 1, phase 2 and deployment."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, cast

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import get_flattened_obs_dim
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, create_mlp
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, unwrap_vec_wrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn
from torch import nn

from sb3_hiddenparam.common import (
    check_choice,
    check_instance,
    check_int,
    check_sizes,
    check_spaces,
    space_from_dict,
    space_to_dict,
)
from sb3_hiddenparam.io import load_archive, save_archive
from sb3_hiddenparam.models.base import archive_errors, check_device
from sb3_hiddenparam.sb3.extractor import ACTIVATIONS
from sb3_hiddenparam.sb3.layout import OBSERVATION_KEY
from sb3_hiddenparam.type_aliases import PathLike
from sb3_hiddenparam.version import __version__

#: Dict keys: the normalised true parameters, the estimate z-hat, whether it is given (1.0).
PARAMS_KEY, LATENT_KEY, LATENT_GIVEN_KEY = "hidden_params", "latent", "latent_given"
MODULE_KINDS = ("conv", "gru")  # the module's architectures: RMA's 1-D convolution, a GRU
_ARCHIVE_KIND = "AdaptationModule"
_SPACES = ("observation_space", "action_space")
_CONV_LAYERS = ((8, 4), (5, 1), (5, 1))  # RMA's (kernel, stride) over its 50-step history
_KEYS = (OBSERVATION_KEY, PARAMS_KEY, LATENT_KEY, LATENT_GIVEN_KEY)
Bounds = Mapping[str, tuple[float, float]]


class _LatentSourceVecEnv(VecEnvWrapper):
    """The Dict observations both phases share; the true parameters read at episode starts."""

    def __init__(self, venv: VecEnv, latent_dim: int, bounds: Bounds | None, labels: bool) -> None:
        check_instance(venv, VecEnv, "venv", "a stable_baselines3 VecEnv (make_vec_env(...))")
        check_spaces(venv.observation_space, venv.action_space)
        self.latent_dim = check_int(latent_dim, "latent_dim", low=1)
        if bounds is None and venv.has_attr("hidden_param_prior"):
            prior = venv.get_attr("hidden_param_prior", [0])[0]
            bounds = {name: prior.bounds(name) for name in prior.names}
        if not isinstance(bounds, Mapping) or not bounds:
            raise TypeError(
                "bounds must be a dict {name: (low, high)} of the keys of info['hidden_params'] "
                f"(None: those of the env's hidden_param_prior, which it lacks), got {bounds!r}"
            )
        #: the parameters, in the order of the ``"hidden_params"`` entries
        self.names = tuple(bounds)
        low, high = np.array(list(bounds.values()), dtype=np.float32).reshape(-1, 2).T
        self._center, self._half = (low + high) / 2, np.where(high > low, (high - low) / 2, 1.0)
        boxes = [spaces.Box(-np.inf, np.inf, (n,)) for n in (len(self.names), self.latent_dim)]
        space = (venv.observation_space, *boxes, spaces.Box(0, 1, (1,)))
        super().__init__(venv, observation_space=spaces.Dict(dict(zip(_KEYS, space, strict=True))))
        #: each sub-env's true parameters, normalised to [-1, 1] over ``bounds``
        self.hidden_params = np.zeros((self.num_envs, len(self.names)), dtype=np.float32)
        self.read_hidden_params = bool(labels)
        self._latent: np.ndarray | None = None  # z-hat of every sub-env (None: not given)

    def reset(self) -> VecEnvObs:
        obs = np.asarray(self.venv.reset(), dtype=np.float32)
        self._start(np.arange(self.num_envs), obs)
        return self._observe(obs)

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        obs, ended = np.asarray(obs, dtype=np.float32), np.flatnonzero(dones)
        last = obs.copy()  # the observation each transition led to: the terminal one at an end
        for i in ended:
            last[i] = infos[i].get("terminal_observation", obs[i])
        self._transition(last)
        if ended.size:
            final = self._observe(last)
            for i in ended:
                if "terminal_observation" in infos[i]:
                    infos[i]["terminal_observation"] = {k: v[i] for k, v in final.items()}
            self._start(ended, obs)
        return self._observe(obs), rewards, dones, infos

    def _transition(self, last: np.ndarray) -> None:  # a vector step led to ``last``
        pass

    def _observe(self, obs: np.ndarray) -> dict:
        """The Dict observations of a batch: z-hat where given, else the true parameters."""
        n, latent = len(obs), self._latent
        params = self.hidden_params.copy() if latent is None else np.zeros_like(self.hidden_params)
        z = np.zeros((n, self.latent_dim), np.float32) if latent is None else latent.copy()
        given = np.full((n, 1), float(latent is not None), dtype=np.float32)
        return dict(zip(_KEYS, (obs, params, z, given), strict=True))

    def _start(self, rows: np.ndarray, obs: np.ndarray) -> None:
        """New episodes in ``rows``: read their parameters from the base VecEnv's reset infos."""
        infos = list(getattr(self.venv.unwrapped, "reset_infos", [])) + [{}] * self.num_envs
        for i in map(int, rows) if self.read_hidden_params else ():
            params = infos[i].get("hidden_params") if isinstance(infos[i], dict) else None
            if not isinstance(params, Mapping) or not set(self.names) <= set(params):
                raise ValueError(
                    f"{type(self).__name__} reads the true hidden parameters at each reset: "
                    f"infos[{i}]['hidden_params'] must be a dict with the keys {list(self.names)}"
                    f", got {params!r}; use an env that reports them (gym_hp_envs envs do)"
                )
            values = np.array([float(params[name]) for name in self.names], dtype=np.float32)
            self.hidden_params[i] = (values - self._center) / self._half


class PrivilegedParamsVecEnv(_LatentSourceVecEnv):
    """
    Phase 1 of RMA: Dict observations ``{"observation": <the env's>, "hidden_params": <the
    true parameters>, "latent": 0, "latent_given": 0}`` for ``"MultiInputPolicy"`` with
    :class:`RMAFeaturesExtractor`, which encodes them into z (PPO trains the encoder end to
    end). They are read from ``info["hidden_params"]`` at each reset (the base VecEnv's
    ``reset_infos``), normalised to [-1, 1] over ``bounds``; keep them out of VecNormalize.

    :param venv: the vectorized env (1-D Box observations, Discrete or 1-D Box actions)
    :param latent_dim: size of z (RMA uses 8)
    :param bounds: ``(low, high)`` by parameter name (keys of ``info["hidden_params"]``, in the
        order of the entries); ``None``: those of the env's ``hidden_param_prior``
    """

    def __init__(self, venv: VecEnv, latent_dim: int = 8, bounds: Bounds | None = None) -> None:
        super().__init__(venv, latent_dim, bounds, labels=True)


class RMAFeaturesExtractor(BaseFeaturesExtractor):
    """
    Features ``concatenate([observation, z])`` of the wrappers' Dict observations. z has two
    sources, chosen per sample by ``latent_given``: 0, ``z = encoder(hidden_params)`` (phase 1:
    an MLP trained by PPO's loss); 1, ``z = latent`` (the module's z-hat: phase 2 and
    deployment). One policy serves both, no weights are swapped, and ``PPO.load`` works.

    :param observation_space: the wrappers' Dict space
    :param encoder_net_arch: hidden sizes of the encoder MLP (its output: ``latent_dim``)
    :param activation_fn: name of the encoder's activation, one of ``ACTIVATIONS``
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        encoder_net_arch: Sequence[int] = (64,),
        activation_fn: str = "tanh",
    ) -> None:
        super().__init__(observation_space, features_dim=1)
        if not isinstance(observation_space, spaces.Dict) or set(observation_space) != set(_KEYS):
            raise TypeError(
                f"RMAFeaturesExtractor needs a Dict observation space with the keys {list(_KEYS)}"
                f" (PrivilegedParamsVecEnv's, 'MultiInputPolicy'), got {observation_space}"
            )
        self.encoder_net_arch = check_sizes(encoder_net_arch, "encoder_net_arch")
        activation = ACTIVATIONS[check_choice(activation_fn, "activation_fn", tuple(ACTIVATIONS))]
        dims = {key: get_flattened_obs_dim(observation_space[key]) for key in _KEYS}
        self.latent_dim = dims[LATENT_KEY]
        arch = list(self.encoder_net_arch)
        self.encoder = nn.Sequential(
            *create_mlp(dims[PARAMS_KEY], self.latent_dim, arch, activation)
        )
        self._features_dim = dims[OBSERVATION_KEY] + self.latent_dim

    def encode(self, params: th.Tensor) -> th.Tensor:
        """z of normalised true parameters (batch, n_params): phase 2's regression target."""
        return cast(th.Tensor, self.encoder(params))

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        given = observations[LATENT_GIVEN_KEY].reshape(-1, 1) > 0.5
        z = th.where(given, observations[LATENT_KEY], self.encode(observations[PARAMS_KEY]))
        return th.cat([observations[OBSERVATION_KEY].flatten(1), z], dim=1)


class AdaptationModule(nn.Module):
    """
    RMA's adaptation module: z-hat from an episode's last ``history`` (observation, action)
    pairs, each an observation and the action that led to it (zero for the episode's first),
    oldest first, zero-padded at the start. Each pair is standardised (zero rows stay zero)
    and embedded (``Linear`` + ReLU); then ``kind="conv"``: RMA's 1-D convolutions (kernels 8,
    5, 5, strides 4, 1, 1) and a linear head, or ``kind="gru"``: a GRU, the head on its end.

    :param observation_space: the env's observation space (a 1-D Box)
    :param action_space: the env's action space (Discrete, one-hot encoded, or a 1-D Box)
    :param latent_dim: size of z (the phase-1 extractor's ``latent_dim``)
    :param history: the number of pairs it reads (RMA: 50)
    :param kind: ``"conv"`` or ``"gru"``
    :param hidden_size: the width of the embedding and the layers
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        latent_dim: int = 8,
        history: int = 50,
        kind: str = "conv",
        hidden_size: int = 32,
    ) -> None:
        super().__init__()
        check_spaces(observation_space, action_space)
        self.observation_space, self.action_space = observation_space, action_space
        self.latent_dim = check_int(latent_dim, "latent_dim", low=1)
        self.history = check_int(history, "history", low=1)
        self.kind = check_choice(kind, "kind", MODULE_KINDS)
        self.hidden_size = check_int(hidden_size, "hidden_size", low=1)
        self.observation_dim = get_flattened_obs_dim(observation_space)
        self.action_dim = _size(action_space)
        self.input_dim = self.observation_dim + self.action_dim
        self.input_mean = nn.Parameter(th.zeros(self.input_dim), requires_grad=False)
        self.input_std = nn.Parameter(th.ones(self.input_dim), requires_grad=False)
        self.input_count = nn.Parameter(th.zeros((), dtype=th.int64), requires_grad=False)
        self.embed = nn.Sequential(nn.Linear(self.input_dim, hidden_size), nn.ReLU())
        layers: list[nn.Module] = []
        length = self.history
        for kernel, stride in _CONV_LAYERS if self.kind == "conv" else ():
            kernel = min(kernel, length)
            layers += [nn.Conv1d(hidden_size, hidden_size, kernel, stride), nn.ReLU()]
            length = (length - kernel) // stride + 1
        self.body = nn.Sequential(*layers) if layers else nn.GRU(hidden_size, hidden_size)
        self.head = nn.Linear(hidden_size * (length if layers else 1), self.latent_dim)

    def encode_actions(self, actions: np.ndarray) -> np.ndarray:
        """A batch of actions, (batch,) or (batch, act_dim), as float32 (batch, action_dim)."""
        array = np.asarray(actions)
        if isinstance(self.action_space, spaces.Discrete):
            index = array.reshape(-1).astype(np.int64) - int(self.action_space.start)
            return np.eye(self.action_dim, dtype=np.float32)[index]
        return array.reshape(len(array), self.action_dim).astype(np.float32)

    def set_input_statistics(self, pairs: np.ndarray | th.Tensor) -> None:
        """
        Standardise the inputs with the statistics of ``pairs`` (the trainer's first rollout).

        :param pairs: (n, input_dim): ``concatenate([observation, encode_actions(action)])``
        """
        data = th.as_tensor(pairs, dtype=th.float32).reshape(-1, self.input_dim)
        std = data.std(0, unbiased=False)
        with th.no_grad():
            self.input_mean.copy_(data.mean(0))
            self.input_std.copy_(th.where(std > 1e-6, std, th.ones_like(std)))
            self.input_count.fill_(len(data))

    def forward(self, histories: th.Tensor) -> th.Tensor:
        """z-hat (batch, latent_dim) of histories (batch, history, input_dim)."""
        valid = (histories != 0).any(-1, keepdim=True)
        x = self.embed(th.where(valid, (histories - self.input_mean) / self.input_std, 0.0))
        if isinstance(self.body, nn.GRU):
            return cast(th.Tensor, self.head(self.body(x.transpose(0, 1))[0][-1]))
        return cast(th.Tensor, self.head(self.body(x.transpose(1, 2)).flatten(1)))

    @th.no_grad()
    def predict(self, histories: np.ndarray) -> np.ndarray:
        """z-hat of NumPy histories (batch, history, input_dim), float32 (batch, latent_dim)."""
        tensor = th.as_tensor(histories, device=self.input_mean.device)
        return cast(np.ndarray, self(tensor.float()).cpu().numpy())

    def save(self, path: PathLike) -> None:
        """
        Save the settings (JSON) and the weights (safetensors) as one archive, atomically.

        :param path: destination file (e.g. ``adaptation.safetensors``)
        """
        keys = ("latent_dim", "history", "kind", "hidden_size")
        settings = {key: getattr(self, key) for key in keys}
        settings |= {key: space_to_dict(getattr(self, key)) for key in _SPACES}
        arrays = {name: t.detach().cpu().numpy() for name, t in self.state_dict().items()}
        metadata = {"settings": settings, "sb3_hiddenparam_version": __version__}
        save_archive(path, _ARCHIVE_KIND, arrays, metadata)

    @classmethod
    def load(cls, path: PathLike, device: Any = "cpu") -> AdaptationModule:
        """
        Load a module saved by :meth:`save` (arrays and JSON: no code from the file runs).

        :param path: the archive
        :param device: where to put it
        :return: the module, in eval mode
        """
        arrays, metadata = load_archive(path, _ARCHIVE_KIND)
        with archive_errors(path, _ARCHIVE_KIND):
            settings = dict(metadata["settings"])
            settings |= {key: space_from_dict(settings[key]) for key in _SPACES}
            module = cls(**settings)
            module.load_state_dict({name: th.as_tensor(a) for name, a in arrays.items()})
        return module.to(check_device(device)).eval()


class AdaptationVecEnv(_LatentSourceVecEnv):
    """
    Deployment of RMA (and its phase 2): :class:`PrivilegedParamsVecEnv`'s Dict observations
    with ``latent`` the module's z-hat, ``latent_given`` 1 and ``hidden_params`` 0: the phase-1
    policy acts on the estimate, ``predict`` and ``evaluate_policy`` work with no labels. Each
    sub-env keeps its last ``module.history`` pairs (:attr:`histories`), cleared at its reset
    and auto-reset. Put it inside ``VecNormalize`` (the module reads raw observations).

    :param venv: the vectorized env, of the spaces the module was built for
    :param module: the :class:`AdaptationModule`
    :param bounds: as :class:`PrivilegedParamsVecEnv`'s (their number sizes ``hidden_params``)
    :param read_hidden_params: read the true parameters into :attr:`hidden_params` (labels)
    """

    def __init__(
        self,
        venv: VecEnv,
        module: AdaptationModule,
        bounds: Bounds | None = None,
        read_hidden_params: bool = False,
    ) -> None:
        check_instance(module, AdaptationModule, "module")
        super().__init__(venv, module.latent_dim, bounds, labels=read_hidden_params)
        dims = (get_flattened_obs_dim(venv.observation_space), _size(venv.action_space))
        if dims != (module.observation_dim, module.action_dim):
            raise ValueError(
                f"the venv's (observation size, action size) is {dims}, but the module was built "
                f"for {(module.observation_dim, module.action_dim)}: use the env it was built for"
            )
        self.module = module
        #: every sub-env's last pairs, oldest first (num_envs, history, input_dim)
        self.histories = np.zeros((self.num_envs, module.history, module.input_dim), np.float32)
        self._latent: np.ndarray = np.zeros((self.num_envs, module.latent_dim), np.float32)
        self._actions = np.zeros((self.num_envs, module.action_dim), np.float32)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = self.module.encode_actions(actions)
        self.venv.step_async(actions)

    def _start(self, rows: np.ndarray, obs: np.ndarray) -> None:
        self.histories[rows] = 0.0
        self.histories[rows, -1, : self.module.observation_dim] = obs[rows]
        self._latent[rows] = self.module.predict(self.histories[rows])
        super()._start(rows, obs)

    def _transition(self, last: np.ndarray) -> None:
        self.histories[:, :-1] = self.histories[:, 1:]
        self.histories[:, -1] = np.concatenate([last, self._actions], axis=1)
        self._latent = self.module.predict(self.histories)


def _size(space: spaces.Space) -> int:
    """An action's size in the module's input: a Discrete's ``n`` (one-hot), a Box's size."""
    return int(space.n) if isinstance(space, spaces.Discrete) else get_flattened_obs_dim(space)


class AdaptationTrainer:
    """
    Phase 2 of RMA, on policy: the phase-1 ``model`` acts with the module's z-hat (the
    :class:`AdaptationVecEnv` in ``venv``); after each rollout of ``n_steps`` vector steps the
    module is fitted (Adam, minibatch MSE) to the frozen phase-1 encoder's z of the true
    parameters, on the last ``buffer_size`` pairs (history, z) collected (data aggregation,
    as DAgger: one rollout holds few episodes). A second :meth:`learn` goes on.

    :param model: the phase-1 model (e.g. ``PPO`` with an :class:`RMAFeaturesExtractor`)
    :param venv: a VecEnv holding an :class:`AdaptationVecEnv` (e.g. in a frozen VecNormalize)
    :param learning_rate: Adam's learning rate
    :param n_steps: vector steps per rollout
    :param batch_size: minibatch size
    :param n_epochs: gradient steps per rollout, in rollout sizes (passes)
    :param buffer_size: the most recent samples trained on
    :param seed: seeds the minibatch order
    """

    def __init__(
        self,
        model: Any,
        venv: VecEnv,
        learning_rate: float = 1e-3,
        n_steps: int = 64,
        batch_size: int = 256,
        n_epochs: int = 10,
        buffer_size: int = 10_000,
        seed: int | None = None,
    ) -> None:
        extractor = getattr(getattr(model, "policy", None), "pi_features_extractor", None)
        check_instance(extractor, RMAFeaturesExtractor, "model.policy.pi_features_extractor")
        self.extractor = cast(RMAFeaturesExtractor, extractor)
        adapt = unwrap_vec_wrapper(check_instance(venv, VecEnv, "venv"), AdaptationVecEnv)
        if adapt is None:
            raise TypeError("venv must hold an AdaptationVecEnv: AdaptationVecEnv(venv, module)")
        self.adapt_env, self.model, self.venv = cast(AdaptationVecEnv, adapt), model, venv
        self.module = self.adapt_env.module
        if self.extractor.latent_dim != self.module.latent_dim:
            raise ValueError(
                f"the module's latent_dim is {self.module.latent_dim}, the policy's z has "
                f"{self.extractor.latent_dim}: build the module with the policy's latent_dim"
            )
        self.n_steps = check_int(n_steps, "n_steps", low=1)
        self.batch_size = check_int(batch_size, "batch_size", low=1)
        self.n_epochs = check_int(n_epochs, "n_epochs", low=1)
        self.buffer_size = check_int(buffer_size, "buffer_size", low=1)
        self._buffer: list[th.Tensor] = []
        self.optimizer = th.optim.Adam(self.module.parameters(), lr=learning_rate)  # checks it
        self._rng = th.Generator().manual_seed(0 if seed is None else check_int(seed, "seed"))
        #: env steps used by :meth:`learn` so far
        self.num_timesteps = 0
        #: per rollout, the module's MSE on it before it is fitted on it (fresh on-policy data)
        self.losses: list[float] = []
        self._last_obs: Any = None

    def _collect(self, n_steps: int) -> tuple[th.Tensor, th.Tensor]:
        """``n_steps`` vector steps acting with z-hat: the histories and their z targets."""
        self.adapt_env.read_hidden_params = True
        if self._last_obs is None:
            self._last_obs = self.venv.reset()
        histories, params = [], []
        for _ in range(n_steps):
            histories.append(self.adapt_env.histories.copy())
            params.append(self.adapt_env.hidden_params.copy())
            actions, _ = self.model.predict(self._last_obs)  # sampled, as in phase 1
            self._last_obs, *_ = self.venv.step(actions)
        params_tensor = th.as_tensor(np.concatenate(params), device=self.model.policy.device)
        with th.no_grad():
            targets = self.extractor.encode(params_tensor)
        device = self.module.input_mean.device
        return th.as_tensor(np.concatenate(histories), device=device), targets.to(device)

    def learn(self, total_timesteps: int) -> int:
        """
        Fit the module on ``total_timesteps`` env steps (rounded up to whole vector steps).

        :param total_timesteps: the env steps to use
        :return: the env steps used (they count against the method's budget)
        """
        check_int(total_timesteps, "total_timesteps", low=1)
        vector_steps = math.ceil(total_timesteps / self.venv.num_envs)
        for start in range(0, vector_steps, self.n_steps):
            histories, targets = self._collect(min(self.n_steps, vector_steps - start))
            if int(self.module.input_count) == 0:
                self.module.set_input_statistics(histories[:, -1].cpu())
            with th.no_grad():
                self.losses.append(float(nn.functional.mse_loss(self.module(histories), targets)))
            self._buffer = [  # the rollout appended, the oldest samples dropped
                th.cat([*self._buffer[i : i + 1], new])[-self.buffer_size :]
                for i, new in enumerate((histories, targets))
            ]
            for _ in range(self.n_epochs * math.ceil(len(histories) / self.batch_size)):
                rows = th.randint(len(self._buffer[1]), (self.batch_size,), generator=self._rng)
                batch, labels = (x[rows.to(x.device)] for x in self._buffer)
                loss = nn.functional.mse_loss(self.module(batch), labels)
                self.optimizer.zero_grad()
                loss.backward()
                self.optimizer.step()
        self.num_timesteps += vector_steps * self.venv.num_envs
        return vector_steps * self.venv.num_envs
