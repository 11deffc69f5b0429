"""RMSE (paper Eq. 53), NRMSE, fit % and R^2 on hand-made signals with known answers.

The references are the definitions of anchors.md §7 written out here: with
``e = y - ŷ``, RMSE = sqrt(mean e^2), NRMSE = ||e|| / ||y - ȳ||, fit % = 100 (1 - NRMSE),
R^2 = 1 - NRMSE^2.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from nlsysid import metrics

# a record with a known spread: mean 2.5, ||y - ȳ|| = sqrt(5), std = sqrt(5/4)
Y = np.array([1.0, 2.0, 3.0, 4.0])
SD = math.sqrt(1.25)


def _signal(n: int = 500) -> np.ndarray:
    t = np.linspace(0.0, 10.0, n)
    return 3.0 + np.sin(t) + 0.5 * np.cos(3.1 * t)


def test_a_perfect_prediction_scores_100_percent():
    y = _signal()
    assert metrics.rmse(y, y) == pytest.approx([0.0])
    assert metrics.nrmse(y, y) == pytest.approx([0.0])
    assert metrics.fit_percent(y, y) == pytest.approx([100.0])
    assert metrics.r2(y, y) == pytest.approx([1.0])


def test_predicting_the_mean_scores_0_percent():
    y = _signal()
    y_hat = np.full_like(y, y.mean())
    assert metrics.rmse(y, y_hat) == pytest.approx([y.std()])
    assert metrics.nrmse(y, y_hat) == pytest.approx([1.0])
    assert metrics.fit_percent(y, y_hat) == pytest.approx([0.0], abs=1e-10)
    assert metrics.r2(y, y_hat) == pytest.approx([0.0], abs=1e-10)


def test_one_wrong_sample_by_hand():
    y_hat = np.array([1.0, 2.0, 3.0, 6.0])  # e = (0, 0, 0, -2): ||e|| = 2
    assert metrics.rmse(Y, y_hat) == pytest.approx([1.0])  # sqrt(4 / 4), Eq. 53
    assert metrics.nrmse(Y, y_hat) == pytest.approx([2.0 / math.sqrt(5.0)])
    assert metrics.fit_percent(Y, y_hat) == pytest.approx(
        [100.0 * (1.0 - 2.0 / math.sqrt(5.0))]
    )
    assert metrics.r2(Y, y_hat) == pytest.approx([1.0 - 4.0 / 5.0])


@pytest.mark.parametrize("c", [0.1, -0.5, 2.0])
def test_a_constant_offset(c):
    y = _signal()
    sd = float(np.sqrt(np.mean((y - y.mean()) ** 2)))
    assert metrics.rmse(y, y + c) == pytest.approx([abs(c)])
    assert metrics.nrmse(y, y + c) == pytest.approx([abs(c) / sd])
    assert metrics.fit_percent(y, y + c) == pytest.approx([100.0 * (1 - abs(c) / sd)])
    assert metrics.r2(y, y + c) == pytest.approx([1.0 - (c / sd) ** 2])


@pytest.mark.parametrize("k", [0.05, 0.25, -0.5, 1.0, 3.0])
def test_scaled_deviations(k):
    """``ŷ = y + k (y - ȳ)``: the error is k times the spread, so NRMSE = |k| exactly."""
    y = _signal()
    y_hat = y + k * (y - y.mean())
    assert metrics.nrmse(y, y_hat) == pytest.approx([abs(k)])
    assert metrics.fit_percent(y, y_hat) == pytest.approx([100.0 * (1.0 - abs(k))])
    assert metrics.r2(y, y_hat) == pytest.approx([1.0 - k * k])


def test_metrics_are_per_channel():
    y = np.column_stack([Y, 10.0 * Y, Y])
    y_hat = np.column_stack([Y + 0.5, 10.0 * Y, Y.mean() + 0 * Y])
    np.testing.assert_allclose(metrics.rmse(y, y_hat), [0.5, 0.0, SD])
    np.testing.assert_allclose(metrics.nrmse(y, y_hat), [0.5 / SD, 0.0, 1.0])
    np.testing.assert_allclose(
        metrics.fit_percent(y, y_hat), [100 * (1 - 0.5 / SD), 100.0, 0.0], atol=1e-12
    )


def test_fit_percent_does_not_depend_on_the_unit():
    y, y_hat = _signal(), _signal() + 0.3 * np.sin(np.arange(500))
    ref = metrics.fit_percent(y, y_hat)
    np.testing.assert_allclose(
        metrics.fit_percent(273.15 + 7 * y, 273.15 + 7 * y_hat), ref
    )
    np.testing.assert_allclose(
        metrics.rmse(7 * y, 7 * y_hat), 7 * metrics.rmse(y, y_hat)
    )


def test_a_constant_record_has_infinite_nrmse():
    y = np.ones(10)
    assert metrics.nrmse(y, y + 0.1) == [math.inf]
    assert metrics.fit_percent(y, y + 0.1) == [-math.inf]


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_diverged_prediction_scores_infinitely_bad(bad):
    y = _signal()
    y_hat = y.copy()
    y_hat[-1] = bad
    assert metrics.rmse(y, y_hat) == [math.inf]
    assert metrics.nrmse(y, y_hat) == [math.inf]
    assert metrics.fit_percent(y, y_hat) == [-math.inf]
    assert metrics.r2(y, y_hat) == [-math.inf]
    out = metrics.evaluate(y, y_hat)
    assert out["rmse"] == out["nrmse"] == math.inf
    assert out["fit_percent"] == out["r2"] == -math.inf


def test_evaluate_scores_the_mask_only():
    y = _signal(100)
    y_hat = y + 0.2 * np.cos(np.arange(100))
    mask = np.zeros(100, dtype=bool)
    mask[::3] = True
    y_hat[1] = math.nan  # not scored: does not count as diverged
    out = metrics.evaluate(y, y_hat, mask)
    a, b = y[mask], y_hat[mask]
    e = a - b
    assert out["n_scored"] == mask.sum() == 34
    assert out["n_excluded_warmup"] == 0
    assert out["rmse"] == pytest.approx(math.sqrt(np.mean(e**2)))
    nr = np.linalg.norm(e) / np.linalg.norm(a - a.mean())
    assert out["nrmse"] == pytest.approx(nr)
    assert out["fit_percent"] == pytest.approx(100.0 * (1.0 - nr))
    assert out["r2"] == pytest.approx(1.0 - nr**2)


def test_evaluate_drops_the_warm_up_and_counts_it():
    y = _signal(200)
    y_hat = y + 0.1
    y_hat[:7] = 1e6  # the warm-up: copied from data or garbage, never scored
    y_hat[:2] = math.nan
    mask = np.ones(200, dtype=bool)
    mask[:4] = False  # 3 of the 7 warm-up samples are in the mask
    out = metrics.evaluate(y, y_hat, mask, n_warmup=7)
    assert out["n_excluded_warmup"] == 3
    assert out["n_scored"] == 193
    sd = float(np.std(y[7:]))
    assert out["rmse"] == pytest.approx(0.1)
    assert out["fit_percent"] == pytest.approx(100.0 * (1.0 - 0.1 / sd))


def test_evaluate_scores_every_channel():
    y = np.column_stack([Y, -Y])
    y_hat = np.column_stack([Y + 1.0, np.zeros(4)])
    out = metrics.evaluate(y, y_hat)
    assert out["rmse/y0"] == pytest.approx(1.0)
    assert out["fit_percent/y0"] == pytest.approx(100.0 * (1.0 - 1.0 / SD))
    # y1: e = -Y, ||e|| / ||y - ȳ|| = sqrt(30) / sqrt(5)
    assert out["rmse/y1"] == pytest.approx(math.sqrt(7.5))
    assert out["nrmse/y1"] == pytest.approx(math.sqrt(6.0))
    assert out["rmse"] == pytest.approx(math.sqrt((1.0 + 7.5) / 2.0))  # pooled
    assert out["nrmse"] == pytest.approx((1.0 / SD + math.sqrt(6.0)) / 2.0)  # mean


def test_evaluate_rejects_bad_shapes_and_empty_scores():
    with pytest.raises(ValueError, match="differ in shape"):
        metrics.evaluate(np.zeros(5), np.zeros(4))
    with pytest.raises(ValueError, match="mask"):
        metrics.evaluate(Y, Y, np.ones(3, dtype=bool))
    with pytest.raises(ValueError, match="no samples left"):
        metrics.evaluate(Y, Y, np.array([True, True, False, False]), n_warmup=2)


def test_metric_directions():
    assert metrics.METRIC_ORDER == {
        "rmse": "min",
        "nrmse": "min",
        "fit_percent": "max",
        "r2": "max",
    }
