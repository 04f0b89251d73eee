"""Analyses of learned hidden-parameter features."""

from sb3_hiddenparam.analysis.imagine import (
    check_imagination,
    imagine_for_values,
    memories_by_value,
    plot_imagined_trajectories,
    real_rollout,
)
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
    "check_imagination",
    "evaluate_hidden_param_estimation",
    "feature_maps",
    "feature_sets",
    "imagine_for_values",
    "knn_scores",
    "maps_for_models",
    "memories_by_value",
    "parameter_task",
    "plot_feature_maps",
    "plot_imagined_trajectories",
    "real_rollout",
    "summarize_estimation",
    "training_policy",
]
