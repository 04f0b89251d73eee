"""``scripts/feature_maps.py``: its ``--quick`` run writes the docs table of the mountain car's
maps (``docs/results/maps_tsne_umap_mountain_car.csv``) with the docs' header, and a continuous
parameter's scores make the layout of ``docs/results/maps_uav_hover.csv``."""

import numpy as np
import pandas as pd
from env_helpers import ROOT, load_script

from sb3_hiddenparam.analysis import feature_maps

DOCS = ROOT / "docs" / "results"


def _header(path):
    return path.read_text(encoding="utf-8").splitlines()[0]


def _read(path):
    return pd.read_csv(path, dtype=str, keep_default_na=False)


def test_quick_mode_writes_the_docs_table(tmp_path, capsys):
    module = load_script("scripts/feature_maps.py")
    csv, scores = tmp_path / "maps.csv", tmp_path / "scores.csv"
    assert module.main(["--quick", "--csv", str(csv), "--scores", str(scores)]) == 0
    assert "t-SNE:" in capsys.readouterr().out
    assert _header(csv) == _header(DOCS / "maps_tsne_umap_mountain_car.csv")
    table = _read(csv)
    *panels, trust = table.to_dict("records")
    assert [row["features"] for row in panels] == [
        "Baseline",
        "Time-Invariant",
        "Time-Invariant + Embedding",
    ]
    cells = pd.DataFrame(panels)
    assert (cells != "").all().all() and set(cells["method"]) == {"t-SNE"}
    # "map silhouette / map kNN accuracy (features' silhouette)", from the raw scores
    raw = pd.read_csv(scores).set_index(["features", "step", "space", "score_name"])["score"]
    get = raw.__getitem__
    expected = (
        f"{get(('Baseline', 10, 'map', 'silhouette')):.2f} / "
        f"{get(('Baseline', 10, 'map', 'knn_accuracy')):.2f} "
        f"({get(('Baseline', 10, 'features', 'silhouette')):.2f})"
    )
    assert panels[0]["step 10"] == expected
    assert trust["features"] == "trustworthiness of every panel" and trust["step 5"] != ""
    low, _, high = trust["step 5"].partition(" to ")
    assert 0 <= float(low) <= float(high or low) <= 1


def test_a_continuous_parameter_gives_the_uav_hover_layout():
    module = load_script("scripts/feature_maps.py")
    rng = np.random.default_rng(0)
    values = rng.uniform(0.0, 0.5, 24)
    features = {
        name: rng.normal(size=(24, 16, 3)) + values[:, None, None] * scale
        for name, scale in (
            ("Baseline", 0),
            ("Time-Invariant", 5),
            ("Time-Invariant + Embedding", 9),
        )
    }
    task = {"kind": "regression", "low": 0.0, "high": 0.5}
    _, scores = feature_maps(features, values, kind=task, method="tsne")
    table = module.docs_table(scores)
    assert ",".join(table.columns) == _header(DOCS / "maps_uav_hover.csv")
    assert (table != "").all().all() and len(table) == 3
    # the parameter shows in the features: a smaller error than none
    error = table.set_index("features")["step 15"].str.split(" ").str[0].astype(float)
    assert error["Time-Invariant + Embedding"] < error["Baseline"]
