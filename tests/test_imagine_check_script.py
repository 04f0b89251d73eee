"""``scripts/imagine_check.py``: its ``--quick`` run updates its env's rows of the docs table
``docs/results/imagined_check_envs.csv`` and keeps the other envs' rows as they are."""

import gymnasium as gym
import pandas as pd
import pytest
from env_helpers import ROOT, load_script

import gym_hp_envs  # noqa: F401  (registers the HP-* ids)

DOCS = ROOT / "docs" / "results" / "imagined_check_envs.csv"


def _read(path):
    return pd.read_csv(path, dtype=str, keep_default_na=False)


def _lines(path):
    return path.read_text(encoding="utf-8").splitlines()


def test_quick_mode_updates_its_rows_and_keeps_the_others(tmp_path, capsys):
    module = load_script("scripts/imagine_check.py")
    fresh = tmp_path / "fresh.csv"
    assert module.main(["--quick", "--out", str(tmp_path / "out"), "--csv", str(fresh)]) == 0
    assert _lines(fresh)[0] == _lines(DOCS)[0] and len(_read(fresh)) == 2
    csv = tmp_path / "imagined_check_envs.csv"
    csv.write_bytes(DOCS.read_bytes())
    old = _read(DOCS)
    assert module.main(["--quick", "--out", str(tmp_path / "out"), "--csv", str(csv)]) == 0
    capsys.readouterr()
    assert _lines(csv)[0] == _lines(DOCS)[0]
    new = _read(csv)
    pd.testing.assert_frame_equal(new.iloc[:2], _read(fresh))  # the same tiny run, seeded
    env = new["env (parameter)"].replace("", pd.NA).ffill()
    ours = new[env.str.startswith("HP-MountainCar-v0")]
    assert list(ours["model"]) == ["Time-Invariant", "Baseline"]
    assert (ours.iloc[0] != "").all()  # the first row: every cell, the second draw seed too
    assert (ours.iloc[1, 1:-1] != "").all() and ours.iloc[1, 0] == ours.iloc[1, -1] == ""
    # the other envs' rows, as they were, in their order
    others = old[~old["env (parameter)"].replace("", pd.NA).ffill().str.startswith("HP-Mountain")]
    pd.testing.assert_frame_equal(
        new[~env.str.startswith("HP-MountainCar-v0")].reset_index(drop=True),
        others.reset_index(drop=True),
    )
    assert new.index[env.str.startswith("HP-MountainCar-v0")].tolist() == [0, 1]
    assert len(new) == len(old)  # replaced, not appended


def test_upsert_appends_a_new_env_and_replaces_one_in_place():
    module = load_script("scripts/imagine_check.py")
    old = _read(DOCS)
    summary = pd.Series(
        {
            "fraction_closer": 0.5,
            "fraction_draws_all_closer": 0.25,
            "mean_matching_error": 0.1,
            "mean_farthest_error": 0.2,
            "spearman_mean": 0.9,
            "spearman_median": 1.0,
        }
    )
    label = "HP-Pusher-v0 (torque strength, {0.5, 0.75, 1})"
    rows = module.docs_rows(label, {"time_invariant": summary}, {"time_invariant": summary})
    assert rows.iloc[0].tolist()[1:] == [
        "Time-Invariant", "0.5", "0.25", "0.100 / 0.200", "0.9 (1.0)", "0.5 / 0.9"
    ]  # fmt: skip
    table = module.upsert(old, rows)
    assert len(table) == len(old) - 1  # the pusher's two rows became one, where they were
    assert table.iloc[2].tolist() == rows.iloc[0].tolist()
    assert table.iloc[3].tolist() == old.iloc[4].tolist()
    other = rows.assign(**{"env (parameter)": "HP-PuckTow-v0 (puck mass, U[0.2, 1] kg)"})
    assert module.upsert(table, other).iloc[-1].tolist() == other.iloc[0].tolist()
    with pytest.raises(ValueError, match="columns"):
        module.upsert(old.drop(columns="model"), rows)


@pytest.mark.parametrize(
    ("env_id", "kwargs", "parameter"),
    [
        ("HP-MountainCar-v0", {}, "gravity_scale"),
        ("HP-Pusher-v0", {}, "torque_strength"),
        ("HP-UAV-v0", {"hidden": "ambient_temperature"}, "ambient_temperature"),
        ("HP-UAVHover-v0", {}, "payload_mass"),
    ],
)
def test_env_labels_are_the_docs_labels(env_id, kwargs, parameter):
    module = load_script("scripts/imagine_check.py")
    env = gym.make(env_id, **kwargs)
    prior = env.unwrapped.hidden_param_prior.to_dict()
    env.close()
    assert module.env_label(env_id, parameter, prior) in set(_read(DOCS).iloc[:, 0])
