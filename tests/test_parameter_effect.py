"""``experiments/parameter_effect.py``: the one-step effect of each hidden parameter's prior
range, on the real envs (small), and its ``--quick`` smoke run."""

import pandas as pd
from env_helpers import ROOT, load_experiment


def test_effects_fall_where_the_physics_puts_them():
    module = load_experiment("parameter_effect")
    table = module.parameter_effect(
        "HP-UAV-v0", {"hidden": ["payload_mass", "ambient_temperature"]}, n_envs=32, n_steps=10
    )
    effect = table.set_index(["parameter", "variable"])["effect"]
    # the payload is felt first by the vertical velocity, the temperature by the battery
    assert effect["payload_mass"].idxmax() == "velocity z"
    assert effect["ambient_temperature"].idxmax() == "battery"
    assert effect["payload_mass", "velocity z"] > 1.0
    # the pack's temperature acts on the rotation only through a capped thrust (rare)
    assert effect["ambient_temperature", "yaw rate"] < 0.05
    puck = module.parameter_effect("HP-PuckPush-v0", {"hidden": ["puck_mass"]}, n_envs=32)
    effect = puck.set_index("variable")["effect"]
    assert effect["goal x"] == 0.0 and effect["goal y"] == 0.0
    assert effect[["puck velocity x", "puck velocity y"]].min() > 0.05
    assert set(puck["parameter"]) == {"puck_mass"}
    none = module.parameter_effect("HP-PuckPush-v0", {"hidden": []}, n_envs=4, n_steps=2)
    assert none.empty


def test_quick_mode_writes_the_table(tmp_path, capsys):
    module = load_experiment("parameter_effect")
    out = tmp_path / "effect"
    module.main(["--quick", "--configs", "puck_tow", "mountain_car", "--out", str(out)])
    table = pd.read_csv(out / "parameter_effect.csv")
    assert set(table["config"]) == {"puck_tow", "mountain_car"}
    assert set(table["parameter"]) == {"puck_mass", "table_friction", "gravity_scale"}
    assert (table["effect"] >= 0).all() and table["moving"].between(0, 1).all()
    assert "share_of_largest" in capsys.readouterr().out


def test_quick_mode_writes_the_docs_table(tmp_path):
    module = load_experiment("parameter_effect")
    docs = ROOT / "docs" / "results" / "parameter_effect.csv"
    csv = tmp_path / "parameter_effect.csv"
    module.main(["--quick", "--out", str(tmp_path / "effect"), "--csv", str(csv)])
    header = csv.read_text(encoding="utf-8").splitlines()[0]
    assert header == docs.read_text(encoding="utf-8").splitlines()[0]
    table = pd.read_csv(csv, dtype=str, keep_default_na=False)
    assert (table != "").all().all() and len(table) >= 1
    # every docs configuration, in the docs' order, with the docs' names
    assert list(dict.fromkeys(table["configuration"])) == list(module.DOCS_CONFIGS.values())
    assert table["effect"].astype(float).ge(0).all()
    assert table["share of steps it moves"].astype(float).between(0, 1).all()


def test_a_wrapped_env_is_measured_one_sub_env_at_a_time():
    module = load_experiment("parameter_effect")
    table = module.parameter_effect("HP-Pendulum-v0", n_envs=8, n_steps=6)
    effect = table.set_index(["parameter", "variable"])["effect"]
    # both act on the angular velocity first; the length (the gravity term) more than the
    # mass (the torque term only)
    assert effect["length"].idxmax() == effect["mass"].idxmax() == "angular velocity"
    assert effect["length", "angular velocity"] > effect["mass", "angular velocity"] > 0
