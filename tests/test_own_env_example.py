"""examples/own_env.py: a standard env wrapped, the pipeline, the report, PPO with the run's
features and without (its --quick mode)."""

from __future__ import annotations

from env_helpers import load_script


def test_own_env_example_quick(tmp_path, capsys):
    example = load_script("examples/own_env.py")
    assert example.main(["--quick", "--out", str(tmp_path / "run")]) == 0
    out = capsys.readouterr().out
    assert "Pendulum-v1 with mass hidden: the contract holds" in out
    assert "Time-Invariant + Embedding" in out
    assert (tmp_path / "run" / "report.md").is_file()
    assert "PPO with the features: return" in out and "PPO without: return" in out
