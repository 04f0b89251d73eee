"""``benchmarks/bench_pipeline.py --quick``: the stage table of both arms (ours, fits one after
the other with unbounded threads), with the same results."""

import runpy
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]


def test_the_pipeline_benchmark_times_every_stage_of_both_arms(tmp_path, capsys):
    module = runpy.run_path(str(ROOT / "benchmarks" / "bench_pipeline.py"))
    out = tmp_path / "bench.csv"
    assert module["main"](["--quick", "--csv", str(out)]) == 0
    table = pd.read_csv(out)
    assert list(table.columns) == ["part", "ours (s)", "reference (s)", "speed-up"]
    parts = set(table["part"])
    assert {"collect", "fit_world_models", "evaluate", "structure", "explain", "total"} <= parts
    assert {"fit: time_invariant_world_model", "fit: embedder", "explain: maps"} <= parts
    assert table[["ours (s)", "reference (s)"]].notna().all().all()
    printed = capsys.readouterr().out
    assert "QUICK (not meaningful)" in printed and "The results differ by at most" in printed
