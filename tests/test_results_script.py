"""``scripts/results.py``: the docs' Results tables and figures from finished runs."""

import pandas as pd
import pytest
from env_helpers import load_script


@pytest.fixture(scope="module")
def runs(quick_run):
    """A parent folder with a --quick run of HP-MountainCar-v0 as ``mountain_car``."""
    return quick_run.parent


@pytest.fixture
def results(monkeypatch, tmp_path):
    """The script, writing into ``tmp_path`` instead of the docs."""
    module = load_script("scripts/results.py")
    monkeypatch.setattr(module, "RESULTS", tmp_path / "results")
    monkeypatch.setattr(module, "FIGURES", tmp_path / "figures")
    return module


def test_tables_figures_and_report_page(results, runs, tmp_path):
    assert results.main(["--runs", str(runs), "--allow-quick"]) == 0
    written = {path.stem for path in (tmp_path / "results").glob("*.csv")}
    assert written == {"runs", *results.TOPICS}
    estimation = pd.read_csv(tmp_path / "results" / "estimation.csv")
    assert set(estimation["run"]) == {"mountain_car"}
    assert set(estimation["features"]) == {
        "Baseline",
        "Time-Invariant",
        "Time-Invariant + Embedding",
    }
    summary = pd.read_csv(runs / "mountain_car" / "results.csv")
    last = summary[summary["step"] == summary["step"].max()].set_index("features")["mean"]
    for _, row in estimation.iterrows():  # the cell is the run's own number
        assert row["last step"].startswith(f"{last[row['features']]:.3f} ± ")
    command = pd.read_csv(tmp_path / "results" / "runs.csv")["command"].item()
    assert command == "hp-analyze run --env HP-MountainCar-v0 --out runs/mountain_car"
    figures = {path.name for path in (tmp_path / "figures").iterdir()}
    assert {"mountain_car_accuracy.png", "mountain_car_maps.png"} <= figures
    page = (tmp_path / "results" / "report_mountain_car.md").read_text()
    assert "```{figure} ../_static/results/mountain_car_accuracy.png\n:alt: estimation" in page


def test_keep_keeps_the_rows_of_other_runs(results, runs, tmp_path):
    (tmp_path / "results").mkdir()
    old = pd.DataFrame({"run": ["pusher", "mountain_car"], "features": ["old", "old"]})
    old.to_csv(tmp_path / "results" / "count.csv", index=False)
    assert results.main(["--runs", str(runs), "--allow-quick", "--keep"]) == 0
    count = pd.read_csv(tmp_path / "results" / "count.csv")
    assert list(dict.fromkeys(count["run"])) == ["mountain_car", "pusher"]  # in RUNS' order
    assert "old" not in set(count.loc[count["run"] == "mountain_car", "features"])


def test_quick_runs_and_missing_runs_are_refused(results, runs, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        results.main(["--runs", str(runs)])
    assert exit_info.value.code == 2 and "--quick" in capsys.readouterr().err
    assert results.main(["--runs", str(tmp_path / "none")]) == 1
    assert "no finished run" in capsys.readouterr().err
