"""PipelineConfig: the settings of one pipeline run, checked; per-env presets; default_config."""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from sb3_hiddenparam.analysis.probes import PROBE_CHOICES
from sb3_hiddenparam.common import check_bool, check_choice, check_float, check_int, check_sizes
from sb3_hiddenparam.data.collect import DEFAULT_HOLD_PROBABILITY, DEFAULT_POLICY
from sb3_hiddenparam.data.policies import ALGORITHMS
from sb3_hiddenparam.models.precision import PRECISIONS


@dataclass
class PipelineConfig:
    """
    Settings of one pipeline run (the paper's scale by default). Every field is checked on
    construction (and again by :func:`run_pipeline`, in case one was changed since): a bad
    value raises a ``ValueError`` or ``TypeError`` that names the field.

    :param env_id: Gymnasium env id
    :param env_kwargs: env keyword arguments
    :param n_train: training trajectories (the paper: 5000)
    :param horizon: transitions per trajectory
    :param policy: data-collection policy, for the training data and the evaluation alike:
        ``"random"``, ``"sticky"`` or an SB3 model file (``.zip``, of ``policy_algorithm``;
        loaded without running code from it, see
        :func:`~sb3_hiddenparam.data.policies.load_policy_file`)
    :param policy_algorithm: the algorithm that saved ``policy``'s file (``"PPO"``, ``"SAC"``,
        ...)
    :param hold_probability: for ``"sticky"``: chance of repeating the previous action
    :param hidden_size: GRU memory size
    :param invariant_size: split memory for the time-invariant model: only this many units are
        time-invariant, the rest a regular memory (the paper's alternative; default: all units)
    :param ordinary_loss_weight: for the time-invariant model, the weight of the loss with the
        true memory beside the permuted-memory loss (the paper: 1; 0: permuted memories only)
    :param time_invariance_limit: refit the time-invariant model with ``ordinary_loss_weight``
        0 when its validation loss with permuted memories is more than this many times the
        one with the true memories (at the kept epoch: the memory holds transient state, which
        the ordinary loss rewards), and keep the fit whose permuted loss is lower (default
        ``None``: never; :func:`auto_settings` sets :data:`AUTO_TIME_INVARIANCE_LIMIT`)
    :param decoder_sizes: hidden layers of the world models' decoder MLP
    :param n_epochs: world-model training epochs (with ``patience``: at most)
    :param patience: stop each world model's training after this many epochs without a new
        lowest validation loss, keeping that epoch's weights (default ``None``: all
        ``n_epochs``, as the presets were measured)
    :param batch_size: trajectories per world-model step
    :param learning_rate: world-model Adam learning rate
    :param embedding_dim: embedding size
    :param n_memories: memories sampled to fit the embedding
    :param n_state_action_pairs: state-action pairs in the latent bisimulation distance (called
        ``n_pairs`` in 0.1; :meth:`from_dict` still reads the old name)
    :param embedding_steps: embedding training steps
    :param n_eval_seeds: evaluation seeds (the paper's protocol, each with fresh data)
    :param n_labelled: labelled trajectories per evaluation seed (the paper: 30)
    :param n_test: test trajectories per evaluation seed (the paper: 100)
    :param n_neighbors: k of the kNN probe
    :param probe: ``"auto"`` (the default: the paper's kNN for an env with one hidden
        parameter, the linear probe for several, see
        :func:`~sb3_hiddenparam.analysis.probe.resolve_probe`; the run records the one it
        used), ``"knn"``, the paper's probe, or ``"linear"`` (ridge regression on the same
        labels, rounded to the nearest value for a discrete parameter; beyond the paper: with
        several parameters the kNN weighs them by how far each moves the features, and cannot
        do better than 0.069 for each of two uniform ones with 30 labels)
    :param n_stateless_seeds: stateless (MLP) world models, one per seed, for the state-effect
        table (0: no understanding stage: no state effects, imagined trajectories or maps)
    :param state_effect_model: the stateful world model of the state-effect table:
        ``"time_invariant"`` (the default: its memory is trained to serve every step of its
        trajectory, so it keeps what stays constant along it and beats the stateless model by
        knowing the parameters) or
        ``"baseline"`` (the baseline GRU, whose memory also keeps the last transitions: that
        helps it on variables no parameter acts on, up to 2x on the UAV's horizontal
        velocities)
    :param n_effect_trajectories: held-out trajectories of the state-effect table
    :param map_method: ``"tsne"`` or ``"umap"`` (the optional ``maps`` extra), for the maps
    :param n_map_trajectories: fresh trajectories in the maps (one point each per panel)
    :param map_iterations: iterations of each map (t-SNE's ``max_iter``, at least 250; UMAP's
        ``n_epochs``), or ``None`` for the library's default (t-SNE: 1000)
    :param seed: seed of everything
    :param quick: the settings are ``--quick``'s tiny budget (:data:`QUICK_OVERRIDES`), a
        smoke test: the report says its numbers mean nothing
    :param data: a saved ``TrajectoryDataset`` to run on instead of collecting (``hp-analyze
        run --data``; :func:`~sb3_hiddenparam.pipeline.datasets.data_config` makes the
        settings): its first trajectories train, the rest are held out for the evaluation
        and the analyses; what needs a simulator (the count, the imagined trajectories) is
        skipped, and the report says so. ``env_id`` is then the env the file records
    :param device: where the world models and the embedder are fitted: ``"auto"`` (the
        default: CUDA when present, else the CPU), ``"cpu"``, ``"cuda"`` or ``"cuda:N"``
        (a CUDA device that is not there is an error when the run starts, not a silent
        fall-back); the fitted models are read back on any machine
    :param precision: the arithmetic the world models train in (their ``precision``):
        ``"float32"``, ``"bfloat16"`` (mixed precision) or ``"auto"`` (bfloat16 on a CPU
        that computes it natively, else float32); ``config.json`` records what it resolved
        to. Runs saved before this setting trained in float32 and read back so
    """

    env_id: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    n_train: int = 5000
    horizon: int = 50
    policy: str = DEFAULT_POLICY
    policy_algorithm: str = "PPO"
    hold_probability: float = DEFAULT_HOLD_PROBABILITY
    hidden_size: int = 32
    invariant_size: int | None = None
    ordinary_loss_weight: float = 1.0
    time_invariance_limit: float | None = None
    decoder_sizes: tuple[int, ...] = (64, 64)
    n_epochs: int = 120
    patience: int | None = None
    batch_size: int = 256
    learning_rate: float = 3e-3
    embedding_dim: int = 16
    n_memories: int = 2000
    n_state_action_pairs: int = 256
    embedding_steps: int = 3000
    n_eval_seeds: int = 5
    n_labelled: int = 30
    n_test: int = 100
    n_neighbors: int = 5
    probe: str = "auto"
    n_stateless_seeds: int = 3
    state_effect_model: str = "time_invariant"
    n_effect_trajectories: int = 500
    map_method: str = "tsne"
    n_map_trajectories: int = 300
    map_iterations: int | None = None
    seed: int = 0
    quick: bool = False
    data: str | None = None
    device: str = "auto"
    precision: str = "float32"

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """
        Check every field; normalise ``decoder_sizes`` to a tuple and ``env_kwargs`` to a dict.

        :raises TypeError: for a value of the wrong type
        :raises ValueError: for a value out of range (the message names the field)
        """

        def name(field_name: str) -> str:
            return f"PipelineConfig.{field_name}"

        if not isinstance(self.env_id, str) or not self.env_id:
            raise TypeError(f"{name('env_id')} must be a Gymnasium env id, got {self.env_id!r}")
        if not isinstance(self.env_kwargs, Mapping):
            raise TypeError(
                f"{name('env_kwargs')} must be a dict of env keyword arguments, got "
                f"{type(self.env_kwargs).__name__}"
            )
        self.env_kwargs = dict(self.env_kwargs)
        for size, low in _INT_FIELDS.items():
            check_int(getattr(self, size), name(size), low=low)
        if not isinstance(self.policy, str) or (
            self.policy not in ("random", "sticky") and not self.policy.endswith(".zip")
        ):
            raise ValueError(
                f"{name('policy')} must be 'random', 'sticky' or an SB3 model file (.zip), got "
                f"{self.policy!r}"
            )
        check_choice(self.policy_algorithm, name("policy_algorithm"), tuple(ALGORITHMS))
        check_choice(self.map_method, name("map_method"), ("tsne", "umap"))
        check_choice(self.probe, name("probe"), PROBE_CHOICES)
        check_choice(self.state_effect_model, name("state_effect_model"), STATE_EFFECT_MODELS)
        check_float(
            self.hold_probability, name("hold_probability"), low=0.0, high=1.0, high_open=True
        )
        if self.invariant_size is not None:
            check_int(self.invariant_size, name("invariant_size"), low=1, high=self.hidden_size)
        if self.patience is not None:
            check_int(self.patience, name("patience"), low=1)
        if self.map_iterations is not None:
            check_int(self.map_iterations, name("map_iterations"), low=250)
        check_float(self.ordinary_loss_weight, name("ordinary_loss_weight"), low=0.0)
        if self.time_invariance_limit is not None:
            check_float(
                self.time_invariance_limit, name("time_invariance_limit"), low=0.0, low_open=True
            )
        self.decoder_sizes = check_sizes(
            self.decoder_sizes, name("decoder_sizes"), allow_empty=False
        )
        check_float(self.learning_rate, name("learning_rate"), low=0.0, low_open=True)
        check_bool(self.quick, name("quick"))
        if self.data is not None and (not isinstance(self.data, str) or not self.data):
            raise TypeError(f"{name('data')} must be a file path or None, got {self.data!r}")
        if not isinstance(self.device, str) or not _DEVICE.fullmatch(self.device):
            raise ValueError(
                f"{name('device')} must be 'auto', 'cpu', 'cuda' or 'cuda:N', got {self.device!r}"
            )
        check_choice(self.precision, name("precision"), PRECISIONS)
        if self.n_labelled < self.n_neighbors:
            raise ValueError(
                f"{name('n_labelled')} must be >= n_neighbors ({self.n_neighbors}) for the kNN "
                f"probe, got {self.n_labelled}"
            )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> PipelineConfig:
        """
        Settings from a dict such as :meth:`to_dict` gives (``config.json``'s ``"config"``);
        the old name ``n_pairs`` is read as ``n_state_action_pairs``.

        :param data: field name -> value
        :return: the checked config
        :raises ValueError: for an unknown field
        """
        if not isinstance(data, Mapping):
            raise TypeError(f"PipelineConfig settings must be a dict, got {type(data).__name__}")
        values = _current_names(data)
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise ValueError(
                f"PipelineConfig has no setting {', '.join(map(repr, unknown))}; settings: "
                f"{', '.join(names)}"
            )
        if "env_id" not in values:
            raise ValueError("PipelineConfig settings need an env_id")
        return cls(**values)

    @classmethod
    def from_saved(cls, data: Mapping[str, Any]) -> PipelineConfig:
        """
        The settings a run saved (``config.json``'s ``"config"``): a setting added since reads
        as what runs had before it (:data:`SAVED_DEFAULTS`), not as today's default.

        :param data: field name -> value
        :return: the checked config
        """
        if not isinstance(data, Mapping):
            return cls.from_dict(data)  # its error
        return cls.from_dict({**SAVED_DEFAULTS, **data})

    def to_dict(self) -> dict[str, Any]:
        """The settings as JSON-serialisable data, as JSON reads them back: the tuples in
        ``env_kwargs`` (``hidden=("payload_mass", "ambient_temperature")``, a ``(low, high)``
        range) as lists, so that the settings of a ``config.json`` compare equal to these."""
        data = dataclasses.asdict(self)
        data["decoder_sizes"] = [int(size) for size in self.decoder_sizes]
        data["env_kwargs"] = _as_json_reads_it(self.env_kwargs)
        return data

    def __eq__(self, other: object) -> bool:
        """Equal settings, as :meth:`to_dict` gives them: a tuple in ``env_kwargs`` equals the
        list that JSON reads back, so a config equals itself read back from ``config.json``."""
        if not isinstance(other, PipelineConfig):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    def differences(self, other: PipelineConfig, *, now: str = "now") -> list[str]:
        """
        The settings in which ``other`` differs from these, as :meth:`to_dict` gives them, each
        as ``"key=<this value> there, <other's value> <now>"`` (for error messages).

        :param other: the settings to compare
        :param now: the word for ``other``'s side
        :return: one entry per differing setting, in field order
        """
        before, current = self.to_dict(), other.to_dict()
        return [
            f"{key}={before.get(key)!r} there, {value!r} {now}"
            for key, value in current.items()
            if before.get(key) != value
        ]

    def world_model_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of both world models (``RecurrentWorldModel``) for these settings."""
        return {
            "hidden_size": self.hidden_size,
            "decoder_sizes": tuple(self.decoder_sizes),
            "n_epochs": self.n_epochs,
            "patience": self.patience,
            "batch_size": self.batch_size,
            "learning_rate": self.learning_rate,
            "seed": self.seed,
            "device": self.device,
            "precision": self.precision,
        }

    def embedder_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``LatentBisimEmbedder`` for these settings."""
        return {
            "embedding_dim": self.embedding_dim,
            "n_memories": self.n_memories,
            "n_state_action_pairs": self.n_state_action_pairs,
            "n_steps": self.embedding_steps,
            "seed": self.seed,
        }

    def collection_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``collect_trajectories`` for the training data."""
        return {
            "n_trajectories": self.n_train,
            "horizon": self.horizon,
            "policy": self.policy,
            "seed": self.seed,
            "env_kwargs": self.env_kwargs,
            "hold_probability": self.hold_probability,
        }


#: The choices of :attr:`PipelineConfig.state_effect_model`.
STATE_EFFECT_MODELS = ("time_invariant", "baseline")

#: The devices a run may name (resolved by :func:`~sb3_hiddenparam.models.check_device`).
_DEVICE = re.compile(r"auto|cpu|cuda(:\d+)?")
#: Integer fields of :class:`PipelineConfig` and their smallest allowed values.
_INT_FIELDS = {
    "n_train": 1,
    "horizon": 1,
    "hidden_size": 1,
    "n_epochs": 1,
    "batch_size": 1,
    "embedding_dim": 1,
    "n_memories": 2,
    "n_state_action_pairs": 1,
    "embedding_steps": 0,
    "n_eval_seeds": 1,
    "n_labelled": 1,
    "n_test": 1,
    "n_neighbors": 1,
    "n_stateless_seeds": 0,
    "n_effect_trajectories": 2,
    "n_map_trajectories": 30,
    "seed": 0,
}
#: What runs saved before a setting existed had: ``PipelineConfig.from_saved`` reads these.
SAVED_DEFAULTS: dict[str, Any] = {"precision": "float32"}
#: Old field name -> new one (read by :meth:`PipelineConfig.from_dict`).
RENAMED_FIELDS = {"n_pairs": "n_state_action_pairs"}


#: Per-env settings that differ from the defaults.
ENV_PRESETS: dict[str, dict[str, Any]] = {
    # batches of 64 for 30 epochs: the optimizer steps of 120 epochs of 256 in a quarter of
    # the passes, and as good a read of gravity (docs/results/fit_budget_mountain_car.csv)
    "HP-MountainCar-v0": {"horizon": 50, "hidden_size": 32, "n_epochs": 30, "batch_size": 64},
    "HP-Pusher-v0": {"horizon": 30, "hidden_size": 64, "n_epochs": 120},
    # batches of 64 for 30 epochs: more optimizer steps than 80 epochs of 256 (2130 against
    # 1440) in less than half the passes, with the payload and temperature read as well
    "HP-UAV-v0": {
        "horizon": 50,
        "hidden_size": 64,
        "n_epochs": 30,
        "batch_size": 64,
        "decoder_sizes": (256, 256),
        "ordinary_loss_weight": 0.0,
        # bfloat16 on a CPU that has it: the same estimates in far less time
        "precision": "auto",
    },
}
#: The UAV's world models as they were measured for the hover task and the puck: 80 epochs of
#: batches of 256 in float32 (the hover task's run gives the PPO study's models).
_UAV_MEASURED = {
    **ENV_PRESETS["HP-UAV-v0"],
    "n_epochs": 80,
    "batch_size": 256,
    "precision": "float32",
}
#: The hover task flies the same vehicle: the same world-model settings.
ENV_PRESETS["HP-UAVHover-v0"] = dict(_UAV_MEASURED)
#: The puck's settings are the UAV's (a small decoder kept transient state in the memory).
ENV_PRESETS["HP-PuckPush-v0"] = dict(_UAV_MEASURED)
#: The towed puck: the same, in batches of 64 trajectories for 60 epochs. Its models were still
#: learning at 80 epochs of batches of 256 (1440 steps; 240 epochs, 4320 steps, read the
#: parameters better); 60 epochs of 64 take those 4320 steps in a quarter of the time.
ENV_PRESETS["HP-PuckTow-v0"] = {**_UAV_MEASURED, "batch_size": 64, "n_epochs": 60}

#: A tiny budget for smoke tests (``--quick``).
QUICK_OVERRIDES: dict[str, Any] = {
    "n_train": 128,
    "horizon": 20,
    "hidden_size": 8,
    "n_epochs": 2,
    "batch_size": 64,
    "n_memories": 64,
    "n_state_action_pairs": 16,
    "embedding_steps": 20,
    "n_eval_seeds": 2,
    "n_labelled": 10,
    "n_test": 20,
    "n_stateless_seeds": 2,
    "n_effect_trajectories": 40,
    "n_map_trajectories": 40,
    "map_iterations": 250,
}


#: What :func:`auto_settings` watches the world models' training with: epochs without a new
#: lowest validation loss before they stop.
AUTO_PATIENCE = 10
#: The longest :func:`auto_settings` trains (epochs) and its batch (trajectories per step).
AUTO_MAX_EPOCHS = 30
AUTO_BATCH_SIZE = 64
#: The :attr:`PipelineConfig.time_invariance_limit` of :func:`auto_settings`. Measured with
#: ``--auto``: the envs it reads well end at 0.77-1.24 (CartPole, both mountain cars,
#: HalfCheetah, the UAV, the Pusher); Pendulum (1.62-1.90) and Hopper (1.57) read worse, and
#: better without the ordinary loss.
AUTO_TIME_INVARIANCE_LIMIT = 1.4


def auto_settings(obs_dim: int, act_dim: int) -> dict[str, Any]:
    """
    World-model settings chosen from the observation and action sizes, for an env without a
    preset (``hp-analyze run --auto``): a memory of 32 units for at most 4 observation
    entries, else 64; a decoder of two layers of 64 units for at most 8 observation and
    action entries together, else 256 (a small decoder kept transient state in the memory
    on the UAV and the puck); and the training length from the data: early stopping with
    :data:`AUTO_PATIENCE`, the best epoch's weights kept.

    The budget is the mountain car's and the UAV's presets': at most 30 epochs of batches of
    64 trajectories (on a CPU a pass costs about the same at any batch size of these models,
    so small batches give the optimizer steps cheaply). The wide decoder trains in
    ``precision="auto"`` (bfloat16 on a CPU that has it: on the UAV it read both parameters as
    well in far less time); the narrow one in float32 (it gains less, and on the mountain car
    one seed read gravity less well).

    :param obs_dim: observation entries
    :param act_dim: action entries (1 for a ``Discrete`` space)
    :return: ``PipelineConfig`` field -> value
    """
    width = 64 if obs_dim + act_dim <= 8 else 256
    return {
        "hidden_size": 32 if obs_dim <= 4 else 64,
        "decoder_sizes": (width, width),
        "batch_size": AUTO_BATCH_SIZE,
        "n_epochs": AUTO_MAX_EPOCHS,
        "patience": AUTO_PATIENCE,
        "precision": "auto" if width > 64 else "float32",
        "time_invariance_limit": AUTO_TIME_INVARIANCE_LIMIT,
    }


def default_config(
    env_id: str,
    *,
    quick: bool = False,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    overrides: Mapping[str, Any] | None = None,
    auto: bool = False,
) -> PipelineConfig:
    """
    The settings for ``env_id``: the paper's scale with the env's preset (or, with ``auto``,
    :func:`auto_settings` from the env's spaces instead), or a tiny budget.

    :param env_id: Gymnasium env id
    :param quick: use :data:`QUICK_OVERRIDES`
    :param seed: seed of everything
    :param env_kwargs: env keyword arguments
    :param overrides: further settings (field name -> value), applied last
    :param auto: choose the world models' sizes and training length without the preset
        (the env is made once to read its spaces)
    :return: the config
    """
    if not isinstance(env_id, str) or not env_id:
        raise TypeError(f"env_id must be a Gymnasium env id, got {env_id!r}")
    spaces = None
    if auto:
        import gymnasium as gym

        env = gym.make(env_id, **(env_kwargs or {}))
        spaces = (env.observation_space, env.action_space)
        env.close()
    settings = base_settings(env_id, quick=quick, spaces=spaces)
    settings.update(env_id=env_id, env_kwargs=env_kwargs or {}, seed=seed)
    return PipelineConfig.from_dict({**settings, **_current_names(overrides or {})})


def base_settings(
    env_id: str, *, quick: bool = False, spaces: tuple[Any, Any] | None = None
) -> dict[str, Any]:
    """
    The settings a run starts from, before its own: the preset of ``env_id`` or, given the
    env's ``(observation_space, action_space)``, the :func:`auto_settings` of their sizes
    (the preset's horizon kept); then :data:`QUICK_OVERRIDES` for ``quick``.

    :param env_id: Gymnasium env id (``module:EnvId``: the preset of ``EnvId``)
    :param quick: use :data:`QUICK_OVERRIDES`
    :param spaces: the env's spaces, for the automatic settings (default: the preset)
    :return: field name -> value
    """
    settings: dict[str, Any] = dict(ENV_PRESETS.get(env_id.split(":")[-1], {}))
    if spaces is not None:
        observation_space, action_space = spaces
        shape = getattr(action_space, "shape", ())
        act_dim = int(shape[0]) if shape else 1  # a Discrete space: one entry
        automatic = auto_settings(int(observation_space.shape[0]), act_dim)
        settings = {"horizon": settings.get("horizon", 50), **automatic}
    if quick:
        settings.update(QUICK_OVERRIDES, quick=True)
    return settings


def _as_json_reads_it(value: Any) -> Any:
    """``value`` with its tuples as lists, in its dicts too (what JSON gives back); the rest
    as is."""
    if isinstance(value, Mapping):
        return {key: _as_json_reads_it(item) for key, item in value.items()}
    if isinstance(value, tuple | list):
        return [_as_json_reads_it(item) for item in value]
    return value


def _current_names(settings: Mapping[str, Any]) -> dict[str, Any]:
    """``settings`` with old field names (:data:`RENAMED_FIELDS`) made current."""
    values = dict(settings)
    for old, new in RENAMED_FIELDS.items():
        if old in values and new not in values:
            values[new] = values.pop(old)
    return values
