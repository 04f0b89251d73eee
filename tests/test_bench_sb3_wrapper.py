"""``benchmarks/bench_sb3_wrapper.py --quick``: every PPO row (both recipes that keep the
features out of the normalisation among them), the step rows and the targets, on either clock."""

import runpy
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("clock", ["wall", "cpu"])
def test_the_wrapper_benchmark_times_every_arm(tmp_path, capsys, clock):
    module = runpy.run_path(str(ROOT / "benchmarks" / "bench_sb3_wrapper.py"))
    out = tmp_path / "bench.csv"
    assert module["main"](["--quick", "--clock", clock, "--csv", str(out)]) == 0
    table = pd.read_csv(out)
    assert list(table.columns) == ["measure", "time", "rate", "vs blind", "target", "met"]
    ppo = table[table.measure.str.startswith("PPO learn: ")]
    arms = {m.removeprefix("PPO learn: ") for m in ppo.measure}
    assert set(module["ppo_arms"]("HP-MountainCar-v0", None, None)) == arms
    assert module["RECIPE"] in arms and "blind" in arms
    targeted = ppo[ppo.target.notna()]
    assert {m.removeprefix("PPO learn: ") for m in targeted.measure} == set(module["TARGET_ROWS"])
    assert set(targeted.met) <= {"yes", "no"}
    assert ppo.time.str.endswith(" CPU" if clock == "cpu" else " s").all()
    assert table.measure.str.startswith("vector step, 16 envs").any()
    assert f"{clock} clock" in capsys.readouterr().out
