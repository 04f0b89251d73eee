"""Analyses of learned hidden-parameter features."""

from sb3_hiddenparam.analysis.disentanglement import (
    DISENTANGLEMENT_COLUMNS,
    AxisFit,
    AxisMatch,
    DCIResult,
    MIGResult,
    axis_correlations,
    dci,
    dci_from_importance,
    disentanglement_scores,
    find_axes,
    mig,
)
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
    "DISENTANGLEMENT_COLUMNS",
    "FEATURE_SETS",
    "MAP_METHODS",
    "MAP_STEPS",
    "AxisFit",
    "AxisMatch",
    "DCIResult",
    "MIGResult",
    "axis_correlations",
    "check_imagination",
    "dci",
    "dci_from_importance",
    "disentanglement_scores",
    "evaluate_hidden_param_estimation",
    "feature_maps",
    "feature_sets",
    "find_axes",
    "imagine_for_values",
    "knn_scores",
    "maps_for_models",
    "memories_by_value",
    "mig",
    "parameter_task",
    "plot_feature_maps",
    "plot_imagined_trajectories",
    "real_rollout",
    "summarize_estimation",
    "training_policy",
]
