"""The disentanglement scores on hand-made features whose answers are known."""

import math

import numpy as np
import pandas as pd
import pytest
from sklearn.linear_model import Lasso
from sklearn.neighbors import KNeighborsRegressor

from sb3_hiddenparam.analysis import (
    DISENTANGLEMENT_COLUMNS,
    axis_correlations,
    dci,
    dci_from_importance,
    disentanglement_scores,
    find_axes,
    mig,
)

N = 600


def uniform_params(n: int = N, seed: int = 0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    return pd.DataFrame({"a": rng.uniform(size=n), "b": rng.uniform(size=n)})


def noise(n: int, d: int, seed: int = 1) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(n, d))


def rotated(params: pd.DataFrame, degrees: float = 45.0) -> np.ndarray:
    angle = math.radians(degrees)
    rotation = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    return params.to_numpy() @ rotation.T


# ---------------------------------------------------------------------- the entropy formulas
def test_dci_from_importance_hand_case():
    # rows: dimensions, columns: parameters; each column already sums to 1
    importance = np.array([[0.5, 1.0], [0.5, 0.0]])
    dimensions, completeness, disentanglement = dci_from_importance(importance)
    # row 0 normalised: (1/3, 2/3), entropy in bits 0.918296; row 1: (1, 0), entropy 0
    h = -(1 / 3) * math.log2(1 / 3) - (2 / 3) * math.log2(2 / 3)
    np.testing.assert_allclose(dimensions["disentanglement"], [1 - h, 1.0])
    np.testing.assert_allclose(dimensions["weight"], [0.75, 0.25])
    assert disentanglement == pytest.approx(0.75 * (1 - h) + 0.25 * 1.0)  # 0.311278
    assert disentanglement == pytest.approx(0.311278, abs=1e-6)
    # column 0: (0.5, 0.5), entropy 1 bit; column 1: (1, 0)
    np.testing.assert_allclose(completeness, [0.0, 1.0], atol=1e-12)


def test_dci_from_importance_scales_each_column():
    scaled = np.array([[5.0, 0.1], [5.0, 0.0]])  # the hand case, columns times 10 and 0.1
    _, completeness, disentanglement = dci_from_importance(scaled)
    assert disentanglement == pytest.approx(0.311278, abs=1e-6)
    np.testing.assert_allclose(completeness, [0.0, 1.0], atol=1e-12)


def test_dci_from_importance_degenerate_cases():
    frame = pd.DataFrame([[0.7], [0.3], [0.0]], columns=["g"])
    dimensions, completeness, disentanglement = dci_from_importance(frame)
    assert math.isnan(disentanglement)  # K = 1: undefined
    assert dimensions["disentanglement"].isna().all()
    np.testing.assert_allclose(dimensions["weight"], [0.7, 0.3, 0.0])
    h = -(0.7 * math.log(0.7) + 0.3 * math.log(0.3)) / math.log(3)
    assert completeness["g"] == pytest.approx(1 - h)
    # a dimension no regressor uses: NaN, weight 0; D = 1: completeness NaN
    dimensions, _, disentanglement = dci_from_importance([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    assert disentanglement == pytest.approx(1.0)
    assert math.isnan(dimensions["disentanglement"][2]) and dimensions["weight"][2] == 0
    assert dci_from_importance([[1.0, 1.0]])[1].isna().all()
    with pytest.raises(ValueError, match="non-negative"):
        dci_from_importance([[1.0, -0.1], [0.0, 1.0]])


# ---------------------------------------------------------------------- DCI and MIG, by case
@pytest.mark.parametrize("regressor", ["gbt", "lasso"])
def test_parameters_themselves_with_noise_dims(regressor):
    params = uniform_params()
    features = np.hstack([params.to_numpy(), noise(N, 6)])
    scores = dci(features, params, regressor=regressor)
    assert scores.disentanglement > 0.95
    assert scores.completeness > 0.95
    assert scores.informativeness > 0.99
    assert (scores.parameters["nmae"] < 0.02).all()
    assert list(scores.importance.idxmax()) == [0, 1]
    assert mig(features, params).mig > 0.85


def test_duplicated_parameter_lowers_completeness_and_mig_only():
    params = uniform_params()
    features = np.hstack([params.to_numpy(), params[["a"]].to_numpy()])  # a twice
    scores = dci(features, params)
    assert scores.disentanglement > 0.95
    assert scores.parameters.loc["a", "completeness"] < 0.9  # a is spread over two dimensions
    assert scores.parameters.loc["b", "completeness"] > 0.95
    result = mig(features, params)
    assert result.parameters.loc["a", "mig"] < 0.05  # two equally good dimensions: no gap
    assert result.parameters.loc["b", "mig"] > 0.85


@pytest.mark.parametrize("regressor", ["gbt", "lasso"])
def test_rotation_mixes_the_parameters(regressor):
    params = uniform_params()
    scores = dci(rotated(params), params, regressor=regressor)
    assert scores.disentanglement < 0.2
    assert scores.completeness < 0.2
    assert scores.informativeness > 0.95
    assert mig(rotated(params), params).mig < 0.2
    # a smaller rotation is in between
    assert 0.2 < dci(rotated(params, 15.0), params, regressor=regressor).disentanglement < 0.9


def test_independent_features_score_at_chance():
    params = uniform_params()
    scores = dci(noise(N, 4), params)
    assert (scores.parameters["r2"] < 0.05).all()
    np.testing.assert_allclose(
        scores.parameters["nmae"], scores.parameters["nmae_chance"], atol=0.03
    )
    assert scores.parameters["nmae_chance"].between(0.22, 0.28).all()  # 1/4 for a uniform value
    assert mig(noise(N, 4), params).mig < 0.05


def test_one_dimension_encoding_two_parameters():
    rng = np.random.default_rng(2)
    params = pd.DataFrame({"a": rng.integers(0, 4, size=N), "b": rng.uniform(size=N)})
    features = np.stack([params["a"] + 0.9 * params["b"], rng.normal(size=N)], axis=1)
    scores = dci(features, params)
    assert scores.disentanglement < 0.2
    assert scores.completeness > 0.9
    assert scores.informativeness > 0.9
    assert mig(features, params).parameters.loc["a", "entropy"] == pytest.approx(math.log(4), 0.01)


def test_permuting_dimensions_changes_no_score():
    params = uniform_params()
    features = np.hstack([rotated(params, 20.0), noise(N, 3)])
    order = [3, 1, 4, 0, 2]
    first, second = dci(features, params), dci(features[:, order], params)
    assert second.disentanglement == pytest.approx(first.disentanglement, abs=0.02)
    assert second.completeness == pytest.approx(first.completeness, abs=0.02)
    assert second.informativeness == pytest.approx(first.informativeness, abs=0.01)
    mi_first, mi_second = mig(features, params), mig(features[:, order], params)
    assert mi_second.mig == pytest.approx(mi_first.mig, abs=1e-12)
    np.testing.assert_allclose(
        mi_second.mutual_information.to_numpy(), mi_first.mutual_information.to_numpy()[order]
    )


def test_seeded_and_deterministic():
    params = uniform_params()
    features = rotated(params, 20.0)
    first, second = dci(features, params, seed=3), dci(features, params, seed=3)
    pd.testing.assert_frame_equal(first.importance, second.importance)
    pd.testing.assert_frame_equal(first.parameters, second.parameters)
    assert dci(features, params, seed=4).parameters["r2"].iloc[0] != first.parameters["r2"].iloc[0]


def test_one_parameter():
    params = uniform_params()
    scores = dci(np.hstack([params[["a"]].to_numpy(), noise(N, 2)]), params["a"])
    assert math.isnan(scores.disentanglement)
    assert scores.completeness > 0.95
    assert list(scores.parameters.index) == ["a"]
    assert list(scores.parameters.columns) == ["completeness", "r2", "nmae", "nmae_chance"]


def test_ranges_and_a_custom_regressor():
    params = uniform_params()
    features = np.hstack([params.to_numpy(), noise(N, 2)])
    plain = dci(features, params, regressor=Lasso(alpha=0.01))
    wide = dci(features, params, regressor=Lasso(alpha=0.01), ranges={"a": 2.0 * np.ptp(params.a)})
    assert wide.parameters.loc["a", "nmae"] == pytest.approx(plain.parameters.loc["a", "nmae"] / 2)
    assert wide.parameters.loc["b", "nmae"] == plain.parameters.loc["b", "nmae"]
    with pytest.raises(TypeError, match="neither feature_importances_ nor coef_"):
        dci(features, params, regressor=KNeighborsRegressor())


def test_mig_quantile_bins_and_categories():
    params = uniform_params()
    features = np.hstack([np.exp(8 * params.to_numpy()), noise(N, 1)])  # long right tails
    assert mig(features, params, binning="quantile").mig > 0.85
    assert mig(features, params, binning="uniform").mig < 0.5  # most rows in the first bins
    discrete = pd.DataFrame({"g": np.repeat([0.5, 1.0, 2.0], N // 3)})
    result = mig(np.stack([discrete["g"], noise(N, 1)[:, 0]], axis=1), discrete)
    assert result.parameters.loc["g", "entropy"] == pytest.approx(math.log(3))
    assert result.mig > 0.9


# ---------------------------------------------------------------------- unsupervised axes
def mixed(seed: int = 0) -> tuple[np.ndarray, pd.DataFrame]:
    """Two independent uniform parameters mixed by a random 2x2 matrix, plus a little noise."""
    rng = np.random.default_rng(seed)
    params = pd.DataFrame({"a": rng.uniform(size=N), "b": rng.uniform(size=N)})
    mixing = rng.normal(size=(2, 2))
    return params.to_numpy() @ mixing.T + 0.01 * rng.normal(size=(N, 2)), params


def test_ica_unmixes_a_linear_mixture_pca_does_not():
    pca_fails = 0
    for seed in range(10):
        features, params = mixed(seed)
        ica = axis_correlations(find_axes(features, method="ica", n_components=2), params)
        assert ica.matched > 0.9 and ica.off_diagonal < 0.2, seed
        assert (ica.assignment["abs_spearman"] > 0.9).all()
        assert sorted(ica.assignment["axis"]) == [0, 1]
        pca = axis_correlations(find_axes(features, method="pca", n_components=2), params)
        pca_fails += pca.off_diagonal > 0.4
    # PCA of two standardised dimensions always gives the diagonals (1, 1) and (1, -1): they
    # track the parameters only where the mixing happens to make them so (seeds 0, 4, 5, 8)
    assert pca_fails == 6


def test_find_axes_seeded_and_transform():
    features, _ = mixed()
    first = find_axes(features, seed=5)
    np.testing.assert_array_equal(first.coordinates, find_axes(features, seed=5).coordinates)
    assert first.coordinates.shape == (N, 2)
    np.testing.assert_allclose(first.transform(features[:10]), first.coordinates[:10], atol=1e-9)
    with pytest.raises(ValueError, match=r"\(M, 2\)"):
        first.transform(noise(10, 3))


def test_axis_correlations_hand_case():
    params = uniform_params()
    axes = np.stack([-params["b"], params["a"] ** 3], axis=1)  # monotone: |Spearman| 1
    match = axis_correlations(axes, params)
    assert match.assignment[["parameter", "axis"]].values.tolist() == [["a", 1], ["b", 0]]
    assert match.matched == pytest.approx(1.0)
    assert match.off_diagonal < 0.15
    single = axis_correlations(axes[:, :1], params)  # one axis: only b is matched
    assert single.assignment["parameter"].tolist() == ["b"]
    assert math.isnan(axis_correlations(axes[:, :1], params["b"]).off_diagonal)


def test_disentanglement_scores_table():
    params = uniform_params(200)
    table = disentanglement_scores(
        {"good": params.to_numpy(), "mixed": rotated(params), "one": params[["a"]].to_numpy()},
        params,
        regressor="lasso",
    )
    assert list(table.columns) == list(DISENTANGLEMENT_COLUMNS)
    assert list(table.index) == ["good", "mixed", "one"] and table.index.name == "features"
    assert table.loc["good", "dci_disentanglement"] > 0.95 > 0.2 > table.loc["mixed", "mig"]
    assert math.isnan(table.loc["one", "mig"])


# ---------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "call, error, match",
    [
        (lambda f, p: dci(f[:, 0], p), ValueError, r"features must have shape \(rows, columns\)"),
        (lambda f, p: dci(f[:5], p.iloc[:5]), ValueError, "N >= 10"),
        (lambda f, p: dci(f, p.iloc[:-1]), ValueError, r"params must have shape \(600, K >= 1\)"),
        (lambda f, p: dci(f, p.to_numpy()), TypeError, "params must be a pandas DataFrame"),
        (lambda f, p: dci(f, p.assign(a="x")), TypeError, r"params\['a'\] must be numeric"),
        (lambda f, p: dci(f, p.assign(a=np.nan)), ValueError, r"params\['a'\] must be finite"),
        (lambda f, p: dci(f, p.assign(b=1.0)), ValueError, r"params\['b'\] must take at least"),
        (lambda f, p: dci(f, p, regressor="svm"), ValueError, "regressor must be one of"),
        (lambda f, p: dci(f, p, regressor=3), TypeError, "regressor must be one of"),
        (lambda f, p: dci(f, p, test_fraction=1.0), ValueError, "test_fraction"),
        (lambda f, p: dci(f, p, ranges={"c": 1.0}), ValueError, r"unknown parameters \['c'\]"),
        (lambda f, p: dci(f, p, ranges={"a": 0.0}), ValueError, r"ranges\['a'\]"),
        (lambda f, p: mig(f[:, :1], p), ValueError, "at least 2 feature dimensions"),
        (lambda f, p: mig(f, p, n_bins=1), ValueError, "n_bins"),
        (lambda f, p: mig(f, p, binning="kmeans"), ValueError, "binning must be one of"),
        (lambda f, p: find_axes(f, method="nmf"), ValueError, "method must be one of"),
        (lambda f, p: find_axes(f, n_components=3), ValueError, "n_components"),
        (lambda f, p: axis_correlations(f[:-1], p), ValueError, r"\(599, K >= 1\)"),
        (lambda f, p: disentanglement_scores({}, p), TypeError, "non-empty mapping"),
    ],
)
def test_bad_input(call, error, match):
    params = uniform_params()
    features = params.to_numpy().copy()
    with pytest.raises(error, match=match):
        call(features, params)


def test_non_finite_features():
    params = uniform_params()
    features = params.to_numpy().copy()
    features[3, 1] = np.inf
    with pytest.raises(ValueError, match=r"features must be finite; found inf at index \(3, 1\)"):
        dci(features, params)
