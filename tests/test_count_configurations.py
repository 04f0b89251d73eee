"""``hp-analyze count``: a run per configuration and seed (reused when finished), then the
tables; and experiments/count_directions.py on one of its runs."""

import contextlib
import io
import json

import pandas as pd
import pytest
from env_helpers import load_experiment

from sb3_hiddenparam.analysis import FEATURE_SETS
from sb3_hiddenparam.pipeline import count_configurations
from sb3_hiddenparam.pipeline.cli import main
from sb3_hiddenparam.pipeline.count_runs import check_configurations

CONFIGS = {"mountain_car": {"env": "HP-MountainCar-v0", "description": "gravity"}}


@pytest.fixture(scope="module")
def counted(tmp_path_factory):
    out = tmp_path_factory.mktemp("count")
    configs = out / "configs.json"
    configs.write_text(json.dumps(CONFIGS))
    printed = io.StringIO()
    argv = ["count", "--out", str(out), "--configs", str(configs), "--seeds", "0", "--quick"]
    argv += ["--backend", "serial"]
    with contextlib.redirect_stdout(printed):
        assert main(argv) == 0
    return out, printed.getvalue()


def test_count_runs_every_configuration_and_gives_its_tables(counted):
    out, printed = counted
    assert (out / "mountain_car" / "seed0" / "count.csv").is_file()
    assert "## count" in printed and "## disentanglement" in printed
    tables = count_configurations(CONFIGS, out, [0], summarize_only=True)
    assert set(tables) >= {"count", "estimation", "disentanglement", "seconds"}
    count = tables["count"]
    assert list(count.index) == [("mountain_car", 1)]  # the env varies one parameter
    assert count["right"].iloc[0] in ("0/1", "1/1")
    # finished runs are reused: a second call trains nothing and gives the same tables
    lines = []
    again = count_configurations(CONFIGS, out, [0], quick=True, backend="serial", log=lines.append)
    assert again["count"].equals(count) and lines == []
    recounted = count_configurations(CONFIGS, out, [0], recount=True, log=lines.append)
    assert recounted["count"].equals(count) and lines[0].startswith("mountain_car seed 0: count")


def test_summarize_only_writes_the_docs_tables(counted, tmp_path):
    out, _ = counted
    csv, dis = tmp_path / "count.csv", tmp_path / "disentanglement.csv"
    argv = ["count", "--out", str(out), "--configs", str(out / "configs.json"), "--seeds", "0"]
    with contextlib.redirect_stdout(io.StringIO()):
        assert (
            main([*argv, "--summarize-only", "--csv", str(csv), "--disentanglement-csv", str(dis)])
            == 0
        )
    table = pd.read_csv(csv)
    assert list(table.columns) == ["configuration", "true", "seed 0", "right", "TwoNN (naive)"]
    assert table["configuration"].tolist() == ["mountain_car"] and table["true"].tolist() == [1]
    assert table["seed 0"].dtype.kind == "i"  # counts, not floats
    scores = pd.read_csv(dis)
    assert scores["features"].tolist() == list(FEATURE_SETS)
    assert {"configuration", "dci_completeness", "ica_matched"} <= set(scores.columns)


def test_the_configurations_are_checked():
    with pytest.raises(ValueError, match=r"configuration 'a' has unknown keys \['hidden'\]"):
        check_configurations({"a": {"env": "HP-MountainCar-v0", "hidden": "x"}})
    with pytest.raises(ValueError, match="configuration 'a' must be an object with an \"env\""):
        check_configurations({"a": {"env_kwargs": {}}})
    with pytest.raises(ValueError, match="non-empty JSON object"):
        check_configurations([])


def test_the_repositorys_configurations_are_valid():
    from pathlib import Path

    from sb3_hiddenparam.pipeline.sweep import sweep_cells

    root = Path(__file__).resolve().parents[1] / "experiments"
    paths = sorted(root.glob("*configs*.json"))  # those of hp-analyze count and sweep
    assert len(paths) >= 8
    for path in paths:
        configurations = check_configurations(json.loads(path.read_text()))
        for cell in sweep_cells(configurations, [0], "/tmp/unused"):
            assert cell.config().env_id == cell.env, path.name  # the settings are valid


def test_count_directions_reads_a_finished_run(counted):
    """experiments/count_directions.py on a quick run: every signal direction with its R^2
    from the parameters, the observed constants and the view ends."""
    out, _ = counted
    count_directions = load_experiment("count_directions")
    csv = out / "directions.csv"
    table = count_directions.main(
        [str(out / "mountain_car" / "seed0"), "--n-trajectories", "100", "--out", str(csv)]
    )
    assert list(table.columns) == [
        "run",
        "features",
        "direction",
        "snr",
        "r2_parameters",
        "r2_constants",
        "r2_view_ends",
    ]
    assert (table.snr > 20).all() and csv.is_file()
    assert set(table.features) <= {"Baseline", "Time-Invariant", "Time-Invariant + Embedding"}
