"""experiments/count_parameters.py: its --quick mode runs end to end and gives its tables."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "experiments"))

import count_parameters  # noqa: E402


def test_quick_mode_runs_and_summarizes(tmp_path):
    tables = count_parameters.main(
        ["--out", str(tmp_path), "--quick", "--configs", "mountain_car", "--seeds", "0"]
    )
    assert set(tables) >= {"count", "estimation", "disentanglement", "seconds"}
    count = tables["count"]
    assert list(count.index) == [("mountain_car", 1)]
    assert count["right"].iloc[0] in ("0/1", "1/1")
    # finished runs are reused: a second call trains nothing and gives the same tables
    again = count_parameters.main(
        ["--out", str(tmp_path), "--quick", "--configs", "mountain_car", "--seeds", "0"]
    )
    assert again["count"].equals(count)


def test_count_directions_reads_a_finished_run(tmp_path):
    """experiments/count_directions.py on a quick run: every signal direction with its R^2
    from the parameters, the observed constants and the view ends."""
    import count_directions

    count_parameters.main(
        ["--out", str(tmp_path), "--quick", "--configs", "mountain_car", "--seeds", "0"]
    )
    out = tmp_path / "directions.csv"
    table = count_directions.main(
        [str(tmp_path / "mountain_car" / "seed0"), "--n-trajectories", "100", "--out", str(out)]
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
    assert (table.snr > 20).all() and out.is_file()
    assert set(table.features) <= {"Baseline", "Time-Invariant", "Time-Invariant + Embedding"}
