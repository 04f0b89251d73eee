"""Every public function and constructor rejects bad input with a clear error.

One table: each row is a bad value for one field of one public entry point (data collection,
the dataset, the world model and the embedder and their methods, saving and loading, the
pipeline settings, the pipeline run, the evaluation, the ``hp-analyze`` command line) and the
error it must raise, whose message must name the field and say what was expected. Each row
runs in an empty folder, which must stay empty or unchanged: nothing is written half-way.
The summary (inputs tried, all rejected) is printed at the end (``pytest -s``).
"""

from dataclasses import dataclass
from pathlib import Path

import bad_inputs_data  # noqa: F401  (each module adds its rows to CASES, in this order)
import bad_inputs_models  # noqa: F401
import bad_inputs_pipeline  # noqa: F401
import pytest
from bad_input_table import CASES, Env

from sb3_hiddenparam import TimeInvariantWorldModel, collect_trajectories


@dataclass
class Tally:
    tried: int = 0
    rejected: int = 0


@pytest.fixture(scope="module")
def tally():
    counts = Tally()
    yield counts
    print(
        f"\nbad inputs: {counts.tried} tried, {counts.rejected} rejected with a clear error "
        f"and nothing written ({len(CASES)} in the table)"
    )


@pytest.fixture(scope="module")
def resources(
    hp_data, baseline_model, ti_model, embedder, wm_kwargs, embedder_kwargs, tmp_path_factory
):
    other = {
        "CartPole": collect_trajectories("CartPole-v1", 4, 3, progress_bar=False),
        "Pendulum": collect_trajectories("Pendulum-v1", 16, 5, progress_bar=False),
    }
    checkpoint = tmp_path_factory.mktemp("checkpoint") / "fit.checkpoint.safetensors"
    TimeInvariantWorldModel(hp_data.observation_space, hp_data.action_space, **wm_kwargs).fit(
        hp_data, checkpoint_path=checkpoint
    )
    return (
        hp_data,
        other,
        baseline_model,
        ti_model,
        embedder,
        dict(wm_kwargs),
        dict(embedder_kwargs),
        checkpoint,
    )


def contents(folder: Path) -> list[tuple[str, int, int]]:
    return sorted(
        (str(p.relative_to(folder)), p.stat().st_size, p.stat().st_mtime_ns)
        for p in folder.rglob("*")
    )


IDS = [f"{i + 1:03d}of{len(CASES)}-{c.name}" for i, c in enumerate(CASES)]


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_bad_input_is_rejected(case, resources, tally, tmp_path):
    env = Env(*resources, folder=tmp_path)
    if case.setup is not None:
        case.setup(env)
    before = contents(tmp_path)
    tally.tried += 1
    with pytest.raises(case.error, match=case.match):
        case.call(env)
    assert contents(tmp_path) == before, "a rejected call wrote or changed files"
    tally.rejected += 1


def test_every_bad_input_was_rejected(tally):
    """Runs last: every row of the table ran and was rejected (skipped for a subset)."""
    if tally.tried < len(CASES):
        pytest.skip(f"only {tally.tried} of {len(CASES)} rows ran (run the whole module)")
    print(f"\n{tally.rejected} of {tally.tried} bad inputs rejected with a clear error")
    assert tally.rejected == tally.tried == len(CASES)
