"""Ensemble SINDy (bagged STLSQ): inclusion probabilities, intervals, block bootstrap."""

from __future__ import annotations

import numpy as np
import pytest

from nlsysid.identify.sindy.ensemble import (
    MIN_GROUPS,
    Ensemble,
    _bootstrap_weights,
    bag,
    inclusion_table,
    support,
    to_metrics,
)
from nlsysid.identify.sindy.regression import scaled_problem, stlsq

SETTINGS = {"scaling": True, "alpha": 1e-12, "max_iter": 20}
NAMES = ["1", "x", "x^2", "x u", "u", "exp(-E/RT)", "y", "y^2", "x y", "u^2"]
EQS = ["dx/dt", "dy/dt"]


def sparse_problem(seed: int = 0, n_groups: int = 100, per_group: int = 6):
    """A known sparse linear-in-features regression with 5 % noise, columns of very
    different scales, rows in groups (segments)."""
    rng = np.random.default_rng(seed)
    n, p = n_groups * per_group, len(NAMES)
    scale = np.logspace(-2, 2, p)
    theta = rng.normal(size=(n, p)) * scale
    theta[:, 0] = 1.0
    xi = np.zeros((2, p))
    xi[0, [1, 4]] = np.array([-2.0, 1.5]) / scale[[1, 4]]
    xi[1, [0, 6, 8]] = [0.3, -1.0 / scale[6], 0.7 / scale[8]]
    clean = theta @ xi.T
    target = clean + 0.05 * clean.std(axis=0) * rng.normal(size=clean.shape)
    groups = np.repeat(np.arange(n_groups), per_group)
    return theta, target, groups, xi


def run(theta, target, groups, seed=1, lam=0.1, n_models=100, **kw) -> Ensemble:
    return bag(
        theta,
        target,
        groups,
        lam,
        n_models=n_models,
        rng=np.random.default_rng(seed),
        **{**SETTINGS, **kw},
    )


def test_true_terms_included_spurious_not():
    theta, target, groups, xi = sparse_problem()
    ens = run(theta, target, groups)
    true = xi != 0
    assert ens.inclusion.shape == xi.shape
    assert np.all((ens.inclusion >= 0) & (ens.inclusion <= 1))
    assert ens.inclusion[true].min() >= 0.95
    assert ens.inclusion[~true].max() <= 0.2
    np.testing.assert_array_equal(support(ens), true)
    assert ens.resampled == "groups" and ens.n_groups == 100 and ens.n_models == 100


def test_intervals_contain_the_true_coefficients():
    theta, target, groups, xi = sparse_problem()
    ens = run(theta, target, groups, quantiles=(0.01, 0.99))
    assert ens.quantiles == (0.01, 0.99)
    assert np.all(ens.coef_lo <= xi) and np.all(xi <= ens.coef_hi)
    assert np.all(ens.coef_lo <= ens.coef_median)
    assert np.all(ens.coef_median <= ens.coef_hi)
    true = xi != 0
    np.testing.assert_allclose(ens.coef_median[true], xi[true], rtol=0.02)
    np.testing.assert_allclose(ens.coef_mean[true], xi[true], rtol=0.02)
    # the bags' spread is the sampling spread: OLS's standard error on the support (a
    # block bootstrap's own error is about 1/sqrt(2 n_groups), 7 % here)
    for i in range(2):
        cols = np.flatnonzero(true[i])
        x = theta[:, cols]
        res = target[:, i] - x @ np.linalg.lstsq(x, target[:, i], rcond=None)[0]
        s2 = res @ res / (x.shape[0] - cols.size)
        se = np.sqrt(np.diag(s2 * np.linalg.inv(x.T @ x)))
        ratio = np.std(ens.coef_bags[:, i, cols], axis=0) / se
        assert np.all((ratio > 0.75) & (ratio < 1.3)), ratio
    # a term no bag keeps has a zero median and a zero-width interval
    never = ens.inclusion == 0
    assert never.any()
    assert np.all(ens.coef_lo[never] == 0) and np.all(ens.coef_hi[never] == 0)


def test_reproducible_for_a_seed():
    theta, target, groups, _ = sparse_problem()
    a = run(theta, target, groups, seed=7, n_models=20)
    b = run(theta, target, groups, seed=7, n_models=20)
    c = run(theta, target, groups, seed=8, n_models=20)
    np.testing.assert_array_equal(a.coef_bags, b.coef_bags)
    np.testing.assert_array_equal(a.inclusion, b.inclusion)
    assert not np.array_equal(a.coef_bags, c.coef_bags)


def group_only_term(n_groups: int):
    """Data whose column 9 is non-zero (and matters) in group 0's rows only."""
    theta, target, groups, xi = sparse_problem(n_groups=n_groups, per_group=20)
    theta[groups != 0, 9] = 0.0
    xi[0, 9] = 3.0 / np.abs(theta[groups == 0, 9]).mean()
    target = target + theta[:, [9]] @ xi[:1, [9]].T * np.array([[1.0, 0.0]])
    return theta, target, groups


def test_bootstrap_resamples_whole_groups():
    # a term seen only in group 0 is kept exactly by the bags that drew group 0:
    # P = 1 - (1 - 1/G)^(fraction G), far from 1 (a row bootstrap draws group 0's rows
    # in practically every bag)
    theta, target, groups = group_only_term(n_groups=10)
    for fraction in (1.0, 0.5):
        ens = run(theta, target, groups, n_models=200, fraction=fraction)
        expected = 1 - 0.9 ** round(10 * fraction)
        assert ens.resampled == "groups"
        assert abs(ens.inclusion[0, 9] - expected) < 0.1, (
            fraction,
            ens.inclusion[0, 9],
        )
    # one group per row: the same data bootstrapped by rows
    ens = run(theta, target, np.arange(groups.size), n_models=50)
    assert ens.inclusion[0, 9] == 1.0


def test_block_bootstrap_sees_correlated_segments():
    # regressors and noise that vary per segment, not per row (as a slow state and a
    # drift would): rows of a segment carry one observation, so resampling rows
    # understates the spread about sqrt(rows per segment) times; segments do not
    rng = np.random.default_rng(5)
    n_groups, per = 40, 20
    groups = np.repeat(np.arange(n_groups), per)
    level = rng.normal(size=(n_groups, 2))[groups]
    theta = np.column_stack(
        [np.ones(groups.size), level + 0.01 * rng.normal(size=level.shape)]
    )
    target = theta @ np.array([[0.5, 2.0, -1.0]]).T
    target = target + 0.1 * rng.normal(size=(n_groups, 1))[groups]
    by_group = run(theta, target, groups, n_models=60, lam=0.01)
    by_row = run(theta, target, np.arange(groups.size), n_models=60, lam=0.01)
    sd_group = np.std(by_group.coef_bags[:, 0, 1])
    sd_row = np.std(by_row.coef_bags[:, 0, 1])
    assert sd_group > 2.5 * sd_row, (sd_group, sd_row)


def test_few_groups_fall_back_to_rows():
    theta, target, groups = group_only_term(n_groups=MIN_GROUPS - 1)
    ens = run(theta, target, groups, n_models=50)
    assert ens.resampled == "rows" and ens.n_groups == MIN_GROUPS - 1
    assert ens.inclusion[0, 9] == 1.0


def test_group_weights_equal_the_duplicated_replicate():
    # the weighted unique rows are the bootstrap replicate with its duplicates
    theta, target, groups, _ = sparse_problem()
    rows, w, how = _bootstrap_weights(np.random.default_rng(3), groups, 100, 1.0)
    assert how == "groups"
    counts = np.round(w**2 / (w**2).min()).astype(int)  # draws per kept row
    np.testing.assert_allclose(w**2 / (w**2).min(), counts)
    # every row of a drawn group is kept, with its group's count
    drawn = np.unique(groups[rows])
    assert np.array_equal(rows, np.flatnonzero(np.isin(groups, drawn)))
    for g in drawn:
        assert np.unique(counts[groups[rows] == g]).size == 1
    dup = np.repeat(rows, counts)
    ww = w[:, None]
    for scaling in (True, False):
        pw = scaled_problem(theta[rows] * ww, target[rows] * ww, scaling)
        pd = scaled_problem(theta[dup], target[dup], scaling)
        for k in ("cs", "ds"):
            np.testing.assert_allclose(pw[k], pd[k])
        np.testing.assert_allclose(pw["a"].T @ pw["a"], pd["a"].T @ pd["a"], atol=1e-12)
        np.testing.assert_allclose(pw["a"].T @ pw["b"], pd["a"].T @ pd["b"], atol=1e-12)
        cw = stlsq(pw["a"], pw["b"], 0.1, alpha=1e-12, max_iter=20)
        cd = stlsq(pd["a"], pd["b"], 0.1, alpha=1e-12, max_iter=20)
        np.testing.assert_allclose(
            cw * pw["ds"][:, None] / pw["cs"], cd * pd["ds"][:, None] / pd["cs"]
        )


def test_library_bagging_counts_candidate_bags_only():
    theta, target, groups, xi = sparse_problem()
    ens = run(theta, target, groups, n_models=60, drop_terms=3)
    left_out = np.isnan(ens.coef_bags)
    assert ens.coef_bags.shape == (60, 2, 10)
    # each bag leaves out the same 3 columns in every equation
    assert np.all(left_out.sum(axis=2) == 3)
    assert np.all(left_out[:, 0] == left_out[:, 1])
    true = xi != 0
    assert ens.inclusion[true].min() >= 0.95
    assert np.all(np.isfinite(ens.coef_median))


def test_support_threshold():
    theta, target, groups = group_only_term(n_groups=10)
    ens = run(theta, target, groups, n_models=100)
    assert support(ens, 0.5)[0, 9]
    assert not support(ens, 0.9)[0, 9]
    assert support(ens, 1.0).sum() <= support(ens, 0.5).sum()
    with pytest.raises(ValueError, match="min_inclusion"):
        support(ens, 0.0)


def test_inclusion_table_lists_every_included_term():
    theta, target, groups, _ = sparse_problem()
    ens = run(theta, target, groups, n_models=30)
    text = inclusion_table(ens, NAMES, EQS)
    lines = text.splitlines()
    assert "30 bags" in lines[0] and "5 % to 95 %" in lines[0]
    body = lines[2:]
    assert len(body) == int(np.count_nonzero(ens.inclusion))
    assert sum(line.endswith("*") for line in body) == int(support(ens).sum())
    assert any(line.startswith("dy/dt") and " x y " in line for line in body)
    with pytest.raises(ValueError, match="feature_names"):
        inclusion_table(ens, NAMES[:-1], EQS)
    with pytest.raises(ValueError, match="target_names"):
        inclusion_table(ens, NAMES, EQS[:1])


def test_metrics_keys_are_mlflow_safe_and_distinct():
    validation = pytest.importorskip("mlflow.utils.validation")
    theta, target, groups, _ = sparse_problem()
    ens = run(theta, target, groups, n_models=30, lam=0.0)  # every term included
    names = [*NAMES[:-2], "x^2 ", "x_2"]  # clash with "x^2" once sanitised
    m = to_metrics(ens, names, EQS)
    n_included = int(np.count_nonzero(ens.inclusion))
    assert len(m) == 3 + 4 * n_included
    for key, value in m.items():
        validation._validate_metric_name(key)
        assert ":" not in key  # MLflow refuses colons on Windows
        assert isinstance(value, float) and np.isfinite(value)
    assert m["ensemble/n_models"] == 30.0
    assert "ensemble/inclusion/dx_dt/exp_-E_RT_" in m
    assert "ensemble/coef_q5/dy/dt/x y" not in m
    assert "ensemble/coef_q95/dy_dt/x u" in m
    clashed = [k for k in m if k.startswith("ensemble/inclusion/dx_dt/x_2")]
    assert len(clashed) == 3  # "x^2", "x^2 " and "x_2" stay apart


BAD = [
    ({"theta": np.ones(10)}, ValueError, "theta"),
    ({"target": np.ones((9, 2))}, ValueError, "target"),
    ({"groups": np.zeros(9, int)}, ValueError, "groups"),
    ({"groups": np.zeros(600)}, ValueError, "groups"),
    ({"n_models": 0}, ValueError, "n_models"),
    ({"n_models": 2.5}, ValueError, "n_models"),
    ({"max_iter": 0}, ValueError, "max_iter"),
    ({"lam": -1.0}, ValueError, "lam"),
    ({"lam": float("nan")}, ValueError, "lam"),
    ({"alpha": -1.0}, ValueError, "alpha"),
    ({"fraction": 0.0}, ValueError, "fraction"),
    ({"fraction": 1.5}, ValueError, "fraction"),
    ({"quantiles": (0.95, 0.05)}, ValueError, "quantiles"),
    ({"drop_terms": 10}, ValueError, "drop_terms"),
    ({"rng": 0}, TypeError, "rng"),
    ({"rng": np.random.RandomState(0)}, TypeError, "rng"),
]


@pytest.mark.parametrize(("change", "exc", "arg"), BAD)
def test_bad_input_one_line_error_naming_the_argument(change, exc, arg):
    theta, target, groups, _ = sparse_problem()
    kw = {
        "theta": theta,
        "target": target,
        "groups": groups,
        "lam": 0.1,
        "n_models": 2,
        "rng": np.random.default_rng(0),
        **SETTINGS,
        **change,
    }
    args = [kw.pop(k) for k in ("theta", "target", "groups", "lam")]
    with pytest.raises(exc, match=arg) as info:
        bag(*args, **kw)
    assert "\n" not in str(info.value)


def test_non_finite_rows_are_refused():
    theta, target, groups, _ = sparse_problem()
    theta[3, 2] = np.inf
    with pytest.raises(ValueError, match="theta has non-finite"):
        run(theta, target, groups, n_models=2)
    theta[3, 2] = 0.0
    target[5, 1] = np.nan
    with pytest.raises(ValueError, match="target has non-finite"):
        run(theta, target, groups, n_models=2)


def test_result_is_read_only():
    theta, target, groups, _ = sparse_problem()
    ens = run(theta, target, groups, n_models=2)
    with pytest.raises(ValueError, match="read-only"):
        ens.inclusion[0, 0] = 0.5
    with pytest.raises(AttributeError):
        ens.lam = 1.0  # type: ignore[misc]
