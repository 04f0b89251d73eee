"""Bad-input rows for data collection and TrajectoryDataset."""

import math

import numpy as np
import pandas as pd
from bad_input_table import (
    ENV_ID,
    INTEGER,
    Env,
    case,
    write_text_file,
)
from data_helpers import ACT, BOX2, OBS, VALID, box_actions, build, valid_inputs, with_value
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer

from sb3_hiddenparam import (
    TrajectoryDataset,
    collect_trajectories,
)


# ---------------------------------------------------------------------- collect_trajectories
def collect(**changes):
    kwargs = {"env_id": ENV_ID, "n_trajectories": 4, "horizon": 3, "progress_bar": False}
    return lambda env: collect_trajectories(**{**kwargs, **changes})


for value in (42, ""):
    case(f"collect.env_id={value!r}", collect(env_id=value), TypeError, "env_id must be a")
for value in ("NoSuchEnv-v0", "HP-MountainCar-v9", "no_such_module:Env-v0", "json:Env-v0"):
    case(f"collect.env_id={value}", collect(env_id=value), ValueError, f"unknown .* {value!r}")
case("collect.env_id=Blackjack", collect(env_id="Blackjack-v1"), TypeError, "1-D Box observ")
for field in ("n_trajectories", "horizon"):
    for value in (0, -1):
        message = f"{field} " + INTEGER.format(low=1, value=value)
        case(f"collect.{field}={value}", collect(**{field: value}), ValueError, message)
    for value in (2.5, "3", None, True):
        message = rf"{field} must be an integer >= 1, got {value!r} \({type(value).__name__}\)"
        case(f"collect.{field}={value!r}", collect(**{field: value}), TypeError, message)
case("collect.policy=greedy", collect(policy="greedy"), ValueError, "policy must be 'random', ")
case("collect.policy=42", collect(policy=42), TypeError, "policy must be a string, a callable")
for value in (1.0, -0.1, math.nan, math.inf):
    message = rf"hold_probability must be a finite number in \[0.0, 1.0\), got {value}"
    case(f"collect.hold_probability={value}", collect(hold_probability=value), ValueError, message)
case("collect.hold_probability='0.5'", collect(hold_probability="0.5"), TypeError, "hold_prob")
case("collect.seed=-1", collect(seed=-1), ValueError, "seed " + INTEGER.format(low=0, value=-1))
case("collect.seed=1.5", collect(seed=1.5), TypeError, "seed must be an integer >= 0")
case("collect.env_kwargs=list", collect(env_kwargs=[1]), TypeError, "env_kwargs must be a dict")
case(
    "collect.env_kwargs-unknown",
    collect(env_kwargs={"no_such_kwarg": 1}),
    ValueError,
    r"env_kwargs \['no_such_kwarg'\] are not all accepted by 'HP-MountainCar-v0'",
)
case(
    "collect.env_kwargs-bad-value",
    collect(env_kwargs={"start_distribution": "nowhere"}),
    ValueError,
    "start_distribution must be one of",
)
case("collect.num_envs=0", collect(num_envs=0), ValueError, "num_envs must be an integer >= 1")
case("collect.num_envs=2.0", collect(num_envs=2.0), TypeError, "num_envs must be an integer")
for field in ("use_rollout", "progress_bar"):
    case(f"collect.{field}='no'", collect(**{field: "no"}), TypeError, f"{field} must be True")

# ---------------------------------------------------------------------- TrajectoryDataset
SHAPE = r"observations must have shape \(N, T\+1, obs_dim\)"
for name, observations in (("2d", OBS[:, :, 0]), ("4d", OBS[..., None]), ("one-2d", OBS[0])):
    case(
        f"dataset.observations-{name}",
        lambda e, o=observations: build(observations=o),
        ValueError,
        SHAPE,
    )
case(
    "dataset.observations-no-transition",
    lambda e: build(observations=OBS[:, :1], actions=ACT[:, :0], lengths=None),
    ValueError,
    r"observations must hold at least one transition \(T\+1 >= 2\)",
)
case(
    "dataset.empty",
    lambda e: build(observations=OBS[:0], actions=ACT[:0], lengths=VALID["lengths"][:0]),
    ValueError,
    r"the dataset is empty: observations has 0 trajectories \(N == 0\)",
)
for field in ("observations", "actions"):
    case(
        f"dataset.{field}-strings",
        lambda e, f=field: build(**{f: np.full(VALID[f].shape, "x")}),
        TypeError,
        f"{field} must be numeric, got dtype",
    )
BAD_ACTIONS = {
    "fewer-rows": (ACT[:-1], r"actions must have shape \(4, 5\) or \(4, 5, act_dim\)"),
    "fewer-steps": (ACT[:, :-1], r"actions must have shape \(4, 5\)"),
    "1d": (ACT[:, 0], r"actions must have shape \(4, 5\)"),
    "4d": (ACT[..., None, None], r"actions must have shape \(4, 5\)"),
    "too-large": (with_value(ACT, (1, 2), 3).astype(int), r"actions must lie in \[0, 3\)"),
    "negative": (with_value(ACT, (0, 0), -1).astype(int), r"actions must lie in \[0, 3\)"),
    "fraction": (with_value(ACT, (0, 0), 0.5), "actions for a Discrete space must be whole"),
    "nan": (with_value(ACT, (0, 0), np.nan), "actions for a Discrete space must be whole"),
}
for name, (actions, message) in BAD_ACTIONS.items():
    case(f"dataset.actions-{name}", lambda e, a=actions: build(actions=a), ValueError, message)
case(
    "dataset.box-actions-size",
    lambda e: build(actions=box_actions()[..., :1].repeat(3, -1), action_space=BOX2),
    ValueError,
    r"actions must have shape \(4, 5, 2\) for Box",
)
T = 5
for name, lengths, message in (
    ("zero", [T, 0, 3, T], r"lengths must lie in \[1, 5\]"),
    ("too-long", [T, T + 1, 3, T], r"lengths must lie in \[1, 5\]"),
    ("too-many", np.full(5, T), r"lengths must be an integer array of shape \(4,\)"),
    ("2d", np.full((4, 1), T), r"lengths must be an integer array of shape \(4,\)"),
    ("float", np.full(4, float(T)), r"lengths must be an integer array of shape \(4,\)"),
):
    case(
        f"dataset.lengths-{name}",
        lambda e, v=lengths: build(lengths=np.asarray(v)),
        ValueError,
        message,
    )
for name, hidden, message in (
    ("too-many-rows", pd.DataFrame({"g": np.ones(5)}), "hidden_params must have one row per"),
    ("too-few-rows", {"g": np.ones(3)}, r"hidden_params must have one row per trajectory \(4\)"),
    ("strings", {"g": ["a", "b", "c", "d"]}, r"hidden_params\['g'\] must be finite numbers"),
    ("missing", {"g": [1.0, None, 2.0, 3.0]}, r"hidden_params\['g'\] must be finite numbers"),
    ("inf", {"g": [1.0, np.inf, 2.0, 3.0]}, r"hidden_params\['g'\] must be finite numbers"),
):
    case(
        f"dataset.hidden_params-{name}",
        lambda e, h=hidden: build(hidden_params=h),
        ValueError,
        message,
    )
case(
    "dataset.observation_space-shape",
    lambda e: build(observation_space=spaces.Box(-1, 1, (3,), np.float32)),
    ValueError,
    r"observation_space has shape \(3,\) but observations have obs_dim 2",
)
case(
    "dataset.observation_space-Discrete",
    lambda e: build(observation_space=spaces.Discrete(2)),
    TypeError,
    "observation_space must be a 1-D gymnasium.spaces.Box",
)
case(
    "dataset.action_space-MultiDiscrete",
    lambda e: build(action_space=spaces.MultiDiscrete([3, 3])),
    TypeError,
    "action_space must be a 1-D Box or a Discrete",
)
for field in ("observations", "actions"):
    for value in (np.nan, np.inf, -np.inf):

        def non_finite(env, field=field, value=value):
            changes = {"actions": box_actions(), "action_space": BOX2}
            changes[field] = with_value(changes.get(field, valid_inputs()[field]), (2, 1, 0), value)
            return build(**changes)

        message = rf"{field} must be finite; found {value} at index \(2, 1, 0\)"
        case(f"dataset.{field}={value}", non_finite, ValueError, message)
case("dataset.metadata=list", lambda e: build(metadata=[1]), TypeError, "metadata must be a dict")
case(
    "dataset.metadata-object",
    lambda e: build(metadata={"x": object()}),
    TypeError,
    "metadata must be JSON-serialisable",
)
case(
    "dataset.metadata-nan",
    lambda e: build(metadata={"x": math.nan}),
    ValueError,
    "metadata must be JSON-serialisable with finite numbers",
)
for value, error, message in (
    (("position",), ValueError, r"one name per observation entry: expected 2 \(obs_dim\), got 1"),
    (("a", "b", "c"), ValueError, r"expected 2 \(obs_dim\), got 3"),
    (("a", "a"), ValueError, "observation_names must be different, got 'a' more than once"),
    (("a", ""), ValueError, "observation_names must be non-empty strings, got '' at index 1"),
    (("a", 1), ValueError, "observation_names must be non-empty strings, got 1 at index 1"),
    ("ab", TypeError, "observation_names must be a sequence of strings, .* got str"),
    (2, TypeError, "observation_names must be a sequence of strings, .* got int"),
):
    case(
        f"dataset.observation_names={value!r}",
        lambda e, v=value: build(observation_names=v),
        error,
        message,
    )
case(
    "from_replay_buffer.observation_names",
    lambda e: TrajectoryDataset.from_replay_buffer(small_buffer(), observation_names=["a"]),
    ValueError,
    r"observation_names must have one name per observation entry: expected 2",
)
for value in (0.0, 1.0, -0.1, 1.5):
    message = rf"fraction must be a finite number in \(0.0, 1.0\), got {value}"
    case(f"dataset.split.fraction={value}", lambda e, v=value: e.data.split(v), ValueError, message)
case("dataset.split.fraction='0.5'", lambda e: e.data.split("0.5"), TypeError, "fraction must be")
case("dataset.split.seed=-1", lambda e: e.data.split(0.5, seed=-1), ValueError, "seed must be")
case("dataset.split-one", lambda e: e.data[:1].split(0.5), ValueError, "cannot split 1 traject")
case("dataset[100]", lambda e: e.data[100], IndexError, "index 100 is out of bounds")


def empty_buffer() -> ReplayBuffer:
    return ReplayBuffer(10, OBS_SPACE, spaces.Discrete(3), device="cpu", n_envs=2)


def small_buffer() -> ReplayBuffer:
    buffer = empty_buffer()
    for t in range(4):
        obs = np.full((2, 2), t / 10, np.float32)
        buffer.add(obs, obs + 0.1, np.array([1, 2]), np.zeros(2), np.array([t == 1] * 2), [{}, {}])
    return buffer


OBS_SPACE = spaces.Box(-1, 1, (2,), np.float32)
for name, value in (("object", object()), ("dict", {"observations": np.zeros(3)}), ("None", None)):
    case(
        f"from_replay_buffer.buffer={name}",
        lambda e, v=value: TrajectoryDataset.from_replay_buffer(v),
        TypeError,
        "buffer must be an SB3 ReplayBuffer",
    )
case(
    "from_replay_buffer.buffer=dataset",
    lambda e: TrajectoryDataset.from_replay_buffer(e.data),
    TypeError,
    r"buffer must be an SB3 ReplayBuffer \(missing 'dones'\), got TrajectoryDataset",
)
case(
    "from_replay_buffer.empty",
    lambda e: TrajectoryDataset.from_replay_buffer(empty_buffer()),
    ValueError,
    "the replay buffer is empty",
)
for field, value in (("horizon", 0), ("min_length", 0), ("min_length", 1.5)):
    case(
        f"from_replay_buffer.{field}={value}",
        lambda e, f=field, v=value: TrajectoryDataset.from_replay_buffer(small_buffer(), **{f: v}),
        (ValueError, TypeError),
        f"{field} must be an integer >= 1",
    )
case(
    "from_replay_buffer.min_length=100",
    lambda e: TrajectoryDataset.from_replay_buffer(small_buffer(), min_length=100),
    ValueError,
    "holds no episode piece with at least 100 transitions",
)


def save_non_json_metadata(env: Env) -> None:
    data = build()
    data.metadata["callback"] = print  # changed after construction
    data.save(env.path())


case("dataset.save-into-a-folder", lambda e: e.data.save(e.folder), IsADirectoryError, "folder")
case("dataset.save-non-json", save_non_json_metadata, TypeError, "cannot save .* JSON-serialis")
case(
    "dataset.load-missing",
    lambda e: TrajectoryDataset.load(e.path("missing")),
    FileNotFoundError,
    "No such archive: .*missing",
)


case(
    "dataset.load-csv",
    lambda e: TrajectoryDataset.load(e.path("data.csv")),
    ValueError,
    r"data\.csv is not a readable sb3_hiddenparam archive",
    setup=write_text_file,
)
