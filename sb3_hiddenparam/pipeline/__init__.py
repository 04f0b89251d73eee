"""The pipeline: a run's settings, its datasets (the seed plan), its folder, the stages shared
by ``hp-analyze run`` and ``explain``, the report, and the command line."""

from sb3_hiddenparam.models import fit_concurrently, torch_threads
from sb3_hiddenparam.pipeline import datasets
from sb3_hiddenparam.pipeline.config import (
    ENV_PRESETS,
    QUICK_OVERRIDES,
    RENAMED_FIELDS,
    STATE_EFFECT_MODELS,
    PipelineConfig,
    auto_settings,
    default_config,
)
from sb3_hiddenparam.pipeline.count_runs import (
    count_configurations,
    load_configurations,
    summarize_counts,
)
from sb3_hiddenparam.pipeline.datasets import (
    SEED_OFFSETS,
    data_config,
    evaluation_sets,
    save_collection,
    training_data,
)
from sb3_hiddenparam.pipeline.executor import BACKENDS, CellOutcome, run_cells
from sb3_hiddenparam.pipeline.explain import (
    explain_run,
    state_effect_null,
    state_effect_seeds,
    stateless_models,
)
from sb3_hiddenparam.pipeline.pooling import pool_imagined, pool_state_effects, pool_sweep
from sb3_hiddenparam.pipeline.run import PipelineResult, run_pipeline
from sb3_hiddenparam.pipeline.run_folder import (
    CHECKPOINT_DIR,
    EXPLAIN_FILES,
    STATE_EFFECT_CHECK_FILES,
    STATELESS_MODEL,
    STRUCTURE_FILES,
    WORLD_MODELS,
    RunFolder,
    load_run,
    load_run_models,
)
from sb3_hiddenparam.pipeline.stages import (
    STATE_EFFECT_LABELS,
    EstimationResult,
    ExplainResult,
    StructureResult,
    count_run,
    estimation_stage,
    state_effect_model,
    structure_stage,
    understanding_stage,
)
from sb3_hiddenparam.pipeline.sweep import (
    SweepCell,
    SweepResult,
    grid_configurations,
    run_sweep,
    sweep_cells,
)

__all__ = [
    "BACKENDS",
    "CHECKPOINT_DIR",
    "ENV_PRESETS",
    "EXPLAIN_FILES",
    "QUICK_OVERRIDES",
    "RENAMED_FIELDS",
    "SEED_OFFSETS",
    "STATELESS_MODEL",
    "STATE_EFFECT_CHECK_FILES",
    "STATE_EFFECT_LABELS",
    "STATE_EFFECT_MODELS",
    "STRUCTURE_FILES",
    "WORLD_MODELS",
    "CellOutcome",
    "EstimationResult",
    "ExplainResult",
    "PipelineConfig",
    "PipelineResult",
    "RunFolder",
    "StructureResult",
    "SweepCell",
    "SweepResult",
    "auto_settings",
    "count_configurations",
    "count_run",
    "data_config",
    "datasets",
    "default_config",
    "estimation_stage",
    "evaluation_sets",
    "explain_run",
    "fit_concurrently",
    "grid_configurations",
    "load_configurations",
    "load_run",
    "load_run_models",
    "pool_imagined",
    "pool_state_effects",
    "pool_sweep",
    "run_cells",
    "run_pipeline",
    "run_sweep",
    "save_collection",
    "state_effect_model",
    "state_effect_null",
    "state_effect_seeds",
    "stateless_models",
    "structure_stage",
    "summarize_counts",
    "sweep_cells",
    "torch_threads",
    "training_data",
    "understanding_stage",
]
