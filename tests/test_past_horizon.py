"""``experiments/past_horizon.py``: its ``--quick`` run writes the two docs tables of
``docs/results/studies.md`` (the table by step and the notes) with the docs' headers."""

import pandas as pd
from env_helpers import ROOT, load_experiment

DOCS = ROOT / "docs" / "results"


def _header(path):
    return path.read_text(encoding="utf-8").splitlines()[0]


def test_quick_mode_writes_the_docs_tables(tmp_path, capsys):
    module = load_experiment("past_horizon")
    table_csv, notes_csv = tmp_path / "table.csv", tmp_path / "notes.csv"
    results = module.main(
        [
            "--quick",
            "--horizon", "200",
            "--steps", "50,100,200",
            "--out", str(tmp_path / "per_seed.csv"),
            "--csv", str(table_csv),
            "--notes-csv", str(notes_csv),
        ]
    )  # fmt: skip
    capsys.readouterr()
    assert _header(table_csv) == _header(DOCS / "past_horizon_mountain_car.csv")
    assert _header(notes_csv) == _header(DOCS / "past_horizon_notes.csv")
    table = pd.read_csv(table_csv, dtype=str, keep_default_na=False)
    notes = pd.read_csv(notes_csv, dtype=str, keep_default_na=False)
    assert (table != "").all().all() and (notes != "").all().all()
    assert len(table) == 4 and len(notes) == 4
    assert set(table["memory"]) == {"running", "held after 10"}  # the quick models' H
    assert table.iloc[:, 2:].map(lambda cell: " ± " in cell).all().all()
    # held after H: every later step scores what H scores, the same cell in each column
    held = table[table["memory"] == "held after 10"].iloc[:, 2:]
    assert (held.nunique(axis=1) == 1).all()
    # the notes' first figure is the per-seed difference held - running at step 200
    ours = results[
        (results["features"] == "Time-Invariant + Embedding")
        & (results["probe"] == "same step")
        & (results["step"] == 200)
    ].pivot_table(index="seed", columns="memory", values="value")
    gain = ours["held"] - ours["running"]
    assert notes.iloc[0, 1] == f"{gain.mean():+.3f} ± {gain.std():.3f}"
    assert notes.iloc[3, 0] == "at step 5" and 5 in set(results["step"])
