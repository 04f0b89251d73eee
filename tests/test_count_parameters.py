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
