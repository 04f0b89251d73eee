"""Bad-input rows for the pipeline settings and run, the evaluation and the CLI."""

import dataclasses

import numpy as np
from bad_input_table import (
    ENV_ID,
    INTEGER,
    QUICK,
    WM_NOT_FITTED,
    CliRejected,
    Env,
    a_file_named_report,
    case,
    report,
    unfinished_run,
)

from sb3_hiddenparam import (
    NotFittedError,
)
from sb3_hiddenparam.analysis import evaluate_hidden_param_estimation, knn_scores, parameter_task
from sb3_hiddenparam.models import FeatureModels
from sb3_hiddenparam.pipeline import PipelineConfig, default_config, run_pipeline

# ---------------------------------------------------------------------- PipelineConfig
CONFIG_INTEGERS = {
    "n_train": 0,
    "horizon": 0,
    "hidden_size": 0,
    "n_epochs": 0,
    "batch_size": 0,
    "embedding_dim": 0,
    "n_memories": 1,
    "n_state_action_pairs": 0,
    "embedding_steps": -1,
    "n_eval_seeds": 0,
    "n_test": 0,
    "n_neighbors": 0,
    "seed": -1,
}
for field, value in CONFIG_INTEGERS.items():
    message = rf"PipelineConfig\.{field} " + INTEGER.format(low=value + 1, value=value)
    case(
        f"PipelineConfig.{field}={value}",
        lambda e, f=field, v=value: PipelineConfig(ENV_ID, **{f: v}),
        ValueError,
        message,
    )
CONFIG_OTHERS = [
    ("env_id", 3, TypeError, r"PipelineConfig\.env_id must be a Gymnasium env id, got 3"),
    ("env_id", "", TypeError, r"PipelineConfig\.env_id must be a Gymnasium env id, got ''"),
    ("env_kwargs", [1], TypeError, r"PipelineConfig\.env_kwargs must be a dict of env keyword"),
    ("n_train", 2.5, TypeError, r"PipelineConfig\.n_train must be an integer >= 1, got 2.5"),
    ("policy", "greedy", ValueError, r"PipelineConfig\.policy must be 'random', 'sticky' or an"),
    ("policy", print, ValueError, r"PipelineConfig\.policy must be 'random', 'sticky' or"),
    ("policy_algorithm", "PPG", ValueError, r"PipelineConfig\.policy_algorithm must be one of"),
    ("data", 3, TypeError, r"PipelineConfig\.data must be a file path or None, got 3"),
    ("hold_probability", 1.0, ValueError, r"PipelineConfig\.hold_probability must be a finite"),
    ("invariant_size", 0, ValueError, r"PipelineConfig\.invariant_size must be an integer in \["),
    ("invariant_size", 33, ValueError, r"PipelineConfig\.invariant_size must be .* \[1, 32\]"),
    ("ordinary_loss_weight", -1.0, ValueError, r"PipelineConfig\.ordinary_loss_weight must be"),
    ("decoder_sizes", (), ValueError, r"PipelineConfig\.decoder_sizes must name at least one"),
    ("decoder_sizes", [0], ValueError, r"PipelineConfig\.decoder_sizes\[0\] must be an integer"),
    ("decoder_sizes", 64, TypeError, r"PipelineConfig\.decoder_sizes must be a sequence of lay"),
    ("learning_rate", 0.0, ValueError, r"PipelineConfig\.learning_rate must be a finite number"),
    ("n_labelled", 4, ValueError, r"PipelineConfig\.n_labelled must be >= n_neighbors \(5\)"),
    ("map_iterations", 100, ValueError, r"PipelineConfig\.map_iterations must be an integer >= 2"),
    ("probe", "ridge", ValueError, r"PipelineConfig\.probe must be one of \('knn', 'lin"),
    (
        "state_effect_model",
        "mlp",
        ValueError,
        r"PipelineConfig\.state_effect_model must be one of \('time_invariant', 'baseline'\), "
        r"got 'mlp'",
    ),
]
for field, value, error, message in CONFIG_OTHERS:
    if field == "env_id":
        call = lambda e, v=value: PipelineConfig(v)  # noqa: E731
    else:
        call = lambda e, f=field, v=value: PipelineConfig(ENV_ID, **{f: v})  # noqa: E731
    case(f"PipelineConfig.{field}={value!r}", call, error, message)
case(
    "PipelineConfig.from_dict-list",
    lambda e: PipelineConfig.from_dict([ENV_ID]),
    TypeError,
    "PipelineConfig settings must be a dict, got list",
)
case(
    "PipelineConfig.from_dict-unknown",
    lambda e: PipelineConfig.from_dict({"env_id": ENV_ID, "n_layers": 3}),
    ValueError,
    "PipelineConfig has no setting 'n_layers'; settings: env_id, env_kwargs, ",
)
case(
    "PipelineConfig.from_dict-no-env_id",
    lambda e: PipelineConfig.from_dict({"n_train": 3}),
    ValueError,
    "PipelineConfig settings need an env_id",
)
case("default_config.env_id=None", lambda e: default_config(None), TypeError, "env_id must be")
case(
    "default_config.overrides-unknown",
    lambda e: default_config(ENV_ID, overrides={"n_layers": 1}),
    ValueError,
    "PipelineConfig has no setting 'n_layers'",
)
case(
    "default_config.overrides-bad-value",
    lambda e: default_config(ENV_ID, quick=True, overrides={"n_epochs": "many"}),
    TypeError,
    r"PipelineConfig\.n_epochs must be an integer >= 1, got 'many' \(str\)",
)

# ---------------------------------------------------------------------- run_pipeline


def changed_config(**changes) -> PipelineConfig:
    config = dataclasses.replace(QUICK)
    for field, value in changes.items():
        setattr(config, field, value)  # after construction: run_pipeline checks again
    return config


case(
    "run_pipeline.config-changed-after-construction",
    lambda e: run_pipeline(changed_config(n_train=0), report(e), progress_bar=False),
    ValueError,
    r"PipelineConfig\.n_train must be an integer >= 1, got 0",
)
case(
    "run_pipeline.checkpoint_every=0",
    lambda e: run_pipeline(QUICK, report(e), progress_bar=False, checkpoint_every=0),
    ValueError,
    "checkpoint_every must be an integer >= 1, got 0",
)
case(
    "run_pipeline.out_dir-is-a-file",
    lambda e: run_pipeline(QUICK, report(e), progress_bar=False),
    ValueError,
    "out_dir must be a folder, but .*report is a file",
    setup=a_file_named_report,
)
case(
    "run_pipeline.resume-other-settings",
    lambda e: run_pipeline(QUICK, report(e), progress_bar=False, resume=True),
    ValueError,
    r"cannot resume the run in .*report: it has other settings \(n_epochs=5 there, 2 now\); "
    "resume with the same settings, or run without --resume",
    setup=unfinished_run,
)
case(
    "run_pipeline.env-without-hidden-parameters",
    lambda e: run_pipeline(
        default_config("CartPole-v1", quick=True), report(e), progress_bar=False
    ),
    ValueError,
    r"CartPole-v1 does not keep the hidden-parameter contract: CartPoleEnv: it has no "
    r"hidden_param_prior attribute .* gym_hp_envs.HiddenParams\(env, ",
)


# ---------------------------------------------------------------------- evaluation
def evaluate(**changes):
    def call(env: Env):
        kwargs = {
            "data": [env.data],
            "models": FeatureModels(env.baseline, env.model, env.embedder),
            "n_labelled": 5,
            "progress_bar": False,
        }
        return evaluate_hidden_param_estimation(**{**kwargs, **changes})

    return call


for field, value, low in (("n_labelled", 4, 5), ("n_neighbors", 0, 1)):
    message = f"{field} " + INTEGER.format(low=low, value=value)
    case(f"evaluate.{field}={value}", evaluate(**{field: value}), ValueError, message)
case(
    "evaluate.n_labelled=all",
    evaluate(n_labelled=48),
    ValueError,
    r"data\[0\] has 48 trajectories: more than n_labelled=48 are needed",
)
case(
    "evaluate.data=env-id",
    evaluate(data=ENV_ID),
    TypeError,
    "takes the evaluation trajectories, not an env id",
)
case("evaluate.data=[]", evaluate(data=[]), TypeError, "non-empty sequence of them")
case(
    "evaluate.models=world-model",
    lambda e: evaluate_hidden_param_estimation([e.data], e.model),
    TypeError,
    r"models must be FeatureModels\(baseline, time_invariant, embedder\), got",
)
case("evaluate.probe=ridge", evaluate(probe="ridge"), ValueError, "probe must be one of")
case(
    "FeatureModels.baseline='model'",
    lambda e: FeatureModels("model", e.model, e.embedder),
    TypeError,
    "baseline must be a fitted RecurrentWorldModel, got str",
)
case(
    "FeatureModels.embedder=world-model",
    lambda e: FeatureModels(e.baseline, e.model, e.model),
    TypeError,
    "embedder must be a fitted LatentBisimEmbedder, got TimeInvariantWorldModel",
)
case(
    "FeatureModels.time_invariant-unfitted",
    lambda e: FeatureModels(e.baseline, e.new_model(), e.embedder),
    NotFittedError,
    WM_NOT_FITTED,
)
case(
    "FeatureModels.embedder-of-another-model",
    lambda e: FeatureModels(e.baseline, e.baseline, e.embedder),
    ValueError,
    "embedder was fitted on another world model than time_invariant",
)
case(
    "evaluate.parameter=friction",
    evaluate(parameter="friction"),
    ValueError,
    r"parameter must name the data's hidden parameters \['gravity_scale'\], got \['friction'\]",
)
case(
    "knn_scores.shapes",
    lambda e: knn_scores(np.zeros((10, 4)), np.ones(10), np.zeros((5, 4, 2)), np.ones(5), {}),
    ValueError,
    r"features must be \(N, T\+1, D\) with equal \(T\+1, D\)",
)
case(
    "parameter_task.no-prior",
    lambda e: parameter_task(None, "gravity_scale"),
    ValueError,
    "the data carry no prior for hidden parameter 'gravity_scale'",
)
case(
    "parameter_task.one-value",
    lambda e: parameter_task({"g": {"kind": "discrete", "values": [1.0]}}, "g"),
    ValueError,
    r"hidden parameter 'g' has a prior with one value only .* it does not vary",
)
case(
    "parameter_task.empty-range",
    lambda e: parameter_task({"g": {"kind": "uniform", "low": 2.0, "high": 2.0}}, "g"),
    ValueError,
    "hidden parameter 'g' has a prior with one value only",
)
case(
    "parameter_task.unknown-kind",
    lambda e: parameter_task({"g": {"kind": "beta"}}, "g"),
    ValueError,
    "unknown prior kind 'beta' for 'g'",
)

# ---------------------------------------------------------------------- the command line
CLI = [
    ("no-command", [], "the following arguments are required: command"),
    ("unknown-command", ["fit"], "invalid choice: 'fit'"),
    ("no-env", ["run", "--out", "x"], "one of the arguments --env --data is required"),
    ("collect-no-env", ["collect", "--out", "x"], "the following arguments are required: --env"),
    ("no-out", ["run", "--env", ENV_ID], "the following arguments are required: --out"),
    ("unknown-flag", None, "unrecognized arguments: --fast"),
]
for name, argv, message in CLI:
    if argv is None:
        call = lambda e: e.cli(*e.run_args("--fast"))  # noqa: E731
    else:
        call = lambda e, a=argv: e.cli(*a)  # noqa: E731
    case(f"cli.{name}", call, CliRejected, message)
for value, message in (
    ("a", "argument --seed: invalid int value: 'a'"),
    ("-1", r"bad setting: PipelineConfig\.seed must be an integer >= 0, got -1"),
):
    case(
        f"cli.--seed={value}",
        lambda e, v=value: e.cli(*e.run_args("--seed", v)),
        CliRejected,
        message,
    )
for env_id in ("NoSuchEnv-v0", "HP-MountainCar-v7", "no_such_module:Env-v0", "json:Env-v0"):

    def unknown(env, env_id=env_id):
        env.cli("run", "--env", env_id, "--out", str(report(env)), "--no-progress")

    case(f"cli.--env={env_id}", unknown, CliRejected, f"unknown env id {env_id!r}")
for item in ("gravity", "=1", ""):
    case(
        f"cli.--env-kwargs={item!r}",
        lambda e, i=item: e.cli(*e.run_args("--env-kwargs", i)),
        CliRejected,
        f"--env-kwargs takes key=value pairs \\(JSON values\\), got {item!r}",
    )
case(
    "cli.--env-kwargs-bad-value",
    lambda e: e.cli(*e.run_args("--env-kwargs", "start_distribution=nowhere")),
    CliRejected,
    "hp-analyze: error: start_distribution must be one of",
)
case(
    "cli.--env-kwargs-unknown",
    lambda e: e.cli(*e.run_args("--env-kwargs", "no_such=1")),
    CliRejected,
    r"hp-analyze: error: env_kwargs \['no_such'\] are not all accepted",
)
for item, message in (
    ("n_epochs", "--set takes key=value pairs"),
    ("n_layers=3", "bad setting: PipelineConfig has no setting 'n_layers'"),
    ("n_epochs=0", r"bad setting: PipelineConfig\.n_epochs must be an integer >= 1, got 0"),
    ("n_epochs=many", r"PipelineConfig\.n_epochs must be an integer >= 1, got 'many' \(str\)"),
    ("policy=greedy", r"PipelineConfig\.policy must be 'random', 'sticky' or an SB3 model file"),
    ("decoder_sizes=[]", r"PipelineConfig\.decoder_sizes must name at least one hidden layer"),
):
    case(
        f"cli.--set={item}", lambda e, i=item: e.cli(*e.run_args("--set", i)), CliRejected, message
    )
case(
    "cli.--out-is-a-file",
    lambda e: e.cli(*e.run_args()),
    CliRejected,
    "--out must be a folder, but .*report' is a file",
    setup=a_file_named_report,
)
case(
    "cli.--resume-other-settings",
    lambda e: e.cli(*e.run_args("--resume")),
    CliRejected,
    r"hp-analyze: error: cannot resume the run in .* \(n_epochs=5 there, 2 now\)",
    setup=unfinished_run,
)
case(
    "cli.env-without-hidden-parameters",
    lambda e: e.cli("run", "--env", "CartPole-v1", "--out", str(report(e)), "--quick"),
    CliRejected,
    "hp-analyze: error: CartPole-v1 does not keep the hidden-parameter contract: .* has no "
    "hidden_param_prior attribute",
)
