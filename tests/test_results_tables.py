"""``docs/results/tables.csv``: where each Results table comes from, complete and true.

Every CSV of ``docs/results`` is listed once, with its kind: ``run`` (gathered from the runs
of ``hp-analyze run`` by ``scripts/results.py``), ``script`` (written by the command given,
which names the script, or an ``hp-analyze`` command, and the table) or ``recorded``
(transcribed from the notes of the day it was measured, which the entry gives). Every listed
table is shown by a page.
"""

import re
import shlex
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
TABLES = pd.read_csv(RESULTS / "tables.csv", dtype=str)
KINDS = {"run", "script", "recorded"}


def shown_tables() -> set[str]:
    """The CSV files the Results pages show (``:file:`` of their csv-tables)."""
    pages = "\n".join(page.read_text() for page in RESULTS.glob("*.md"))
    return set(re.findall(r":file: (\S+\.csv)", pages))


def test_every_table_is_listed_once_and_shown():
    listed = list(TABLES["table"])
    assert len(listed) == len(set(listed)), "a table listed twice"
    on_disk = {p.name for p in RESULTS.glob("*.csv")} - {"tables.csv"}
    assert set(listed) == on_disk, (
        f"not listed: {sorted(on_disk - set(listed))}; missing: {sorted(set(listed) - on_disk)}"
    )
    assert set(TABLES["kind"]) <= KINDS
    assert shown_tables() >= set(listed) | {"tables.csv"}, sorted(set(listed) - shown_tables())


@pytest.mark.parametrize(
    "table,command",
    list(TABLES.loc[TABLES["kind"] == "script", ["table", "written by"]].itertuples(index=False)),
)
def test_script_tables_name_their_script_and_file(table, command):
    words = shlex.split(command)
    if words[0] == "hp-analyze":  # the package's own command writes it (sweep --pooled-csv)
        assert f"docs/results/{table}" in words, command
        return
    assert words[0] == "python" and (ROOT / words[1]).is_file(), command
    # the command writes this very table: its path, or the folder with the file named, or
    # (features_benefit's --table-csv T.csv) the table beside which it writes T_seeds.csv
    target = f"docs/results/{table}"
    beside = table.endswith("_seeds.csv") and f"{target[:-10]}.csv" in words
    named = "docs/results" in words and table in (ROOT / words[1]).read_text()
    assert target in words or beside or named, command


def test_run_tables_are_written_by_the_results_script():
    results = (ROOT / "scripts" / "results.py").read_text()
    for table in TABLES.loc[TABLES["kind"] == "run", "table"]:
        assert re.search(rf'"{re.escape(table[:-4])}"', results), table
    assert set(TABLES.loc[TABLES["kind"] == "run", "written by"]) == {"python scripts/results.py"}


def test_recorded_tables_give_the_day_they_were_measured():
    for entry in TABLES.loc[TABLES["kind"] == "recorded", "written by"]:
        assert re.search(r"\(.*2026-\d\d-\d\d.*\)$", entry), entry


@pytest.mark.parametrize(
    "script,table", [("probe_floor", "probe_floor.csv"), ("disentanglement_checks", None)]
)
def test_small_study_scripts_write_their_docs_table(script, table, tmp_path):
    from env_helpers import load_script

    table = table or f"{script}.csv"
    out = tmp_path / table
    load_script(f"scripts/{script}.py").main(["--quick", "--csv", str(out)])
    docs = pd.read_csv(RESULTS / table, dtype=str)
    got = pd.read_csv(out, dtype=str)
    assert list(got.columns) == list(docs.columns)
    assert len(got) == len(docs) and got.notna().any(axis=1).all()
    if script == "probe_floor":  # perfect features: the linear probe reads them exactly
        floors = got.set_index(["probe", "hidden parameters (each uniform)"]).iloc[:, -1]
        assert (floors["linear"].astype(float) < 0.01).all()
        assert floors["kNN"].astype(float).is_monotonic_increasing


#: The env-check scripts (``scripts/env_checks``) and the tables their ``--csv-dir`` writes.
ENV_CHECKS = (
    "pusher_checks",
    "puck_push_checks",
    "puck_tow_checks",
    "uav_checks",
    "uav_hover_checks",
)


@pytest.mark.parametrize("script", ENV_CHECKS)
def test_env_check_scripts_write_their_docs_tables(script, tmp_path):
    """``--quick --csv-dir``: the docs' tables, with their header and rows, every cell filled."""
    from env_helpers import load_script

    module = load_script(f"scripts/env_checks/{script}.py")
    assert module.main(["--quick", "--csv-dir", str(tmp_path)]) == 0
    for name in module.CSV_NAMES.values():
        written = pd.read_csv(tmp_path / name, dtype=str, keep_default_na=False)
        docs = pd.read_csv(RESULTS / name, dtype=str, keep_default_na=False)
        assert list(written.columns) == list(docs.columns), name  # what the page shows
        assert len(written) == len(docs) > 0, name
        assert (written != "").all(axis=None), name
        listed = TABLES.set_index("table").loc[name, "written by"]
        assert f"scripts/env_checks/{script}.py --csv-dir docs/results" in listed
