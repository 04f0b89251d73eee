"""Analyses of learned hidden-parameter features."""

from sb3_hiddenparam.analysis.probe import (
    FEATURE_SETS,
    evaluate_hidden_param_estimation,
    feature_sets,
    knn_scores,
    parameter_task,
    summarize_estimation,
    training_policy,
)

__all__ = [
    "FEATURE_SETS",
    "evaluate_hidden_param_estimation",
    "feature_sets",
    "knn_scores",
    "parameter_task",
    "summarize_estimation",
    "training_policy",
]
