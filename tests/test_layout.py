"""The house: the layers import only the layers below them, there is no import circle, the
public names of 0.1 still import, and the experiments use the public API only."""

import ast
import importlib
import sys
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

import import_graph  # noqa: E402

#: sb3_hiddenparam's layers, lowest first: a module may import its own layer and those below.
LAYERS = (
    ("ground", ("common", "io", "type_aliases", "version", "_aliases")),
    ("data", ("data",)),
    ("models", ("models",)),
    ("analysis", ("analysis",)),
    ("sb3", ("sb3",)),
    ("pipeline", ("pipeline",)),
)
#: Inside the pipeline, lowest first: what a run reads and writes, the stages, then the report
#: and the commands. Nothing below the stages calls back up into one.
PIPELINE = (
    ("config",),
    ("datasets", "run_folder"),
    ("stages",),
    ("sections",),
    ("report",),
    ("run", "explain"),
    ("count_runs",),
    ("cli",),
)


def _rank(module: str, package: str, layers) -> int | None:
    parts = module.split(".")
    if len(parts) < 2 or parts[0] != package:
        return None
    for rank, (_, names) in enumerate(layers):
        if parts[1] in names:
            return rank
    return None


def test_no_import_circle():
    for package in import_graph.PACKAGES:
        assert import_graph.circles(import_graph.import_graph([package])) == []


def test_each_layer_imports_only_the_layers_below():
    graph = import_graph.import_graph(["sb3_hiddenparam"])
    wrong = []
    for module, targets in graph.items():
        rank = _rank(module, "sb3_hiddenparam", LAYERS)
        for target in targets:
            below = _rank(target, "sb3_hiddenparam", LAYERS)
            if rank is not None and below is not None and below > rank:
                wrong.append(f"{module} -> {target}")
    assert wrong == []


def test_inside_the_pipeline_nothing_calls_back_up():
    graph = import_graph.import_graph(["sb3_hiddenparam"])
    floors = [(f"sb3_hiddenparam.pipeline.{name}" for name in names) for names in PIPELINE]
    rank = {module: i for i, modules in enumerate(floors) for module in modules}
    wrong = [
        f"{module} -> {target}"
        for module, targets in graph.items()
        for target in targets
        if module in rank and target in rank and rank[target] > rank[module]
    ]
    assert wrong == []


def test_the_packages_do_not_import_each_other_but_for_the_env_metadata():
    """gym_hp_envs never imports sb3_hiddenparam; sb3_hiddenparam reads the observation
    metadata an env declares through gym_hp_envs' public readers, its command line
    registers the HP-* ids (and so does a sweep's worker), and the run checks the
    hidden-parameter contract before it collects (``check_hidden_param_env``)."""
    allowed = {"sb3_hiddenparam.data.collect", "sb3_hiddenparam.data.buffers"}
    allowed |= {"sb3_hiddenparam.pipeline.cli", "sb3_hiddenparam.pipeline.datasets"}
    allowed |= {"sb3_hiddenparam.pipeline.sweep"}
    found = set()
    for package, other in (("gym_hp_envs", "sb3_hiddenparam"), ("sb3_hiddenparam", "gym_hp_envs")):
        for name, path in import_graph.modules([package]).items():
            tree = ast.parse(path.read_text(encoding="utf-8"))
            for node in ast.walk(tree):
                names = (
                    [a.name for a in node.names]
                    if isinstance(node, ast.Import)
                    else [node.module or ""]
                    if isinstance(node, ast.ImportFrom)
                    else []
                )
                if any(n == other or n.startswith(other + ".") for n in names):
                    found.add(name)
    assert found <= allowed, sorted(found - allowed)


#: Every module path of 0.1 and a name it had (aliases of the modules that hold them now).
OLD_PATHS = [
    ("sb3_hiddenparam.world_model", "TimeInvariantWorldModel"),
    ("sb3_hiddenparam.mlp_world_model", "MLPWorldModel"),
    ("sb3_hiddenparam.embedding", "LatentBisimEmbedder"),
    ("sb3_hiddenparam.data", "TrajectoryDataset"),
    ("sb3_hiddenparam.collect", "collect_trajectories"),
    ("sb3_hiddenparam.buffers", "dataset_from_buffer"),
    ("sb3_hiddenparam.checkpoint", "CHECKPOINT_KIND"),
    ("sb3_hiddenparam.base", "BaseEstimator"),
    ("sb3_hiddenparam.torch_layers", "WorldModelNetwork"),
    ("sb3_hiddenparam.online_memory", "OnlineMemoryMixin"),
    ("sb3_hiddenparam.concurrency", "fit_concurrently"),
    ("sb3_hiddenparam.config", "PipelineConfig"),
    ("sb3_hiddenparam.pipeline", "run_pipeline"),
    ("sb3_hiddenparam.explain", "explain_run"),
    ("sb3_hiddenparam.explain", "load_run"),
    ("sb3_hiddenparam.report", "write_report"),
    ("sb3_hiddenparam.report", "summary_table"),
    ("sb3_hiddenparam.cli", "main"),
    ("sb3_hiddenparam.sb3", "HiddenParamVecEnv"),
    ("sb3_hiddenparam.analysis", "evaluate_hidden_param_estimation"),
]


@pytest.mark.parametrize(("module", "name"), OLD_PATHS)
def test_the_old_module_paths_still_import(module, name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        assert getattr(importlib.import_module(module), name) is not None


def test_an_old_module_path_warns_and_names_the_new_one():
    sys.modules.pop("sb3_hiddenparam.world_model", None)
    with pytest.warns(DeprecationWarning, match=r"sb3_hiddenparam.world_model moved.*models"):
        from sb3_hiddenparam.world_model import TimeInvariantWorldModel
    from sb3_hiddenparam import TimeInvariantWorldModel as current

    assert TimeInvariantWorldModel is current


#: The packages whose ``__all__`` is the public API (a module itself is public when its
#: package's ``__all__`` names it).
PUBLIC = (
    "sb3_hiddenparam",
    "sb3_hiddenparam.io",
    "sb3_hiddenparam.data",
    "sb3_hiddenparam.models",
    "sb3_hiddenparam.analysis",
    "sb3_hiddenparam.sb3",
    "sb3_hiddenparam.pipeline",
    "gym_hp_envs",
    "gym_hp_envs.wrappers",
)


def _private_imports(path: Path) -> list[str]:
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if not isinstance(node, ast.ImportFrom) or not node.module:
            continue
        if node.module.split(".")[0] not in ("sb3_hiddenparam", "gym_hp_envs"):
            continue
        if node.module not in PUBLIC and not _is_public_family(node.module):
            found.append(f"{path.name}:{node.lineno} from {node.module}")
            continue
        public = set(getattr(importlib.import_module(node.module), "__all__", ()))
        found += [
            f"{path.name}:{node.lineno} {node.module}.{a.name}"
            for a in node.names
            if a.name not in public
        ]
    return found


def _is_public_family(module: str) -> bool:
    """An env family's package (``gym_hp_envs.uav``) is public: its ``__all__``."""
    parts = module.split(".")
    return (
        len(parts) == 2
        and parts[0] == "gym_hp_envs"
        and hasattr(importlib.import_module(module), "__all__")
    )


@pytest.mark.parametrize("path", sorted((ROOT / "experiments").glob("*.py")), ids=lambda p: p.name)
def test_experiments_import_only_the_public_api(path):
    assert _private_imports(path) == []
