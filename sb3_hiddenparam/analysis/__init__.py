"""Analyses of learned hidden-parameter features."""

from sb3_hiddenparam.analysis.maps import (
    MAP_METHODS,
    MAP_STEPS,
    feature_maps,
    maps_for_models,
    plot_feature_maps,
)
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
    "MAP_METHODS",
    "MAP_STEPS",
    "evaluate_hidden_param_estimation",
    "feature_maps",
    "feature_sets",
    "knn_scores",
    "maps_for_models",
    "parameter_task",
    "plot_feature_maps",
    "summarize_estimation",
    "training_policy",
]
