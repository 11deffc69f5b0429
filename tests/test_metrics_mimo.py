"""Every output channel is scored (issue 24): per-channel metrics, their declared
aggregates, SISO scores exactly as before, and the predictions frame and figure with every
channel (the MIMO job that logs every channel to MLflow: tests/test_experiment.py).

The aggregates are :data:`nlsysid.metrics.AGGREGATES`: NRMSE, fit % and R^2 are means
over the channels; RMSE is the root of the mean of the squared channel RMSEs.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from nlsysid import metrics
from nlsysid.viz import predictions_frame, true_vs_predicted

T = np.linspace(0.0, 10.0, 400)
Y1 = 3.0 + np.sin(T) + 0.5 * np.cos(3.1 * T)
Y2 = -1.0 + 0.2 * np.cos(0.7 * T) + 0.1 * np.sin(5.0 * T)
Y = np.column_stack([Y1, Y2])
#: the predictions frame of two inputs and two outputs
FRAME_2X2 = ["t", "u", "u1", "y_true", "y_pred", "y_true1", "y_pred1", "test"]
SD1, SD2 = float(np.std(Y1)), float(np.std(Y2))


def test_perfect_on_output_1_and_wrong_on_output_2_scores_badly():
    # output 1 exact; output 2 predicted by its mean (fit 0 %): half the job done
    y_hat = np.column_stack([Y1, np.full_like(Y2, Y2.mean())])
    out = metrics.evaluate(Y, y_hat)
    assert out["fit_percent"] == pytest.approx(50.0)
    assert out["nrmse"] == pytest.approx(0.5)
    assert out["r2"] == pytest.approx(0.5)
    assert out["rmse"] == pytest.approx(math.sqrt(SD2**2 / 2.0))
    assert out["fit_percent/y0"] == pytest.approx(100.0)
    assert out["fit_percent/y1"] == pytest.approx(0.0, abs=1e-10)
    # output 2 with the wrong sign of its variation: worse than predicting the mean
    y_bad = np.column_stack([Y1, 2.0 * Y2.mean() - Y2])
    bad = metrics.evaluate(Y, y_bad)
    assert bad["fit_percent"] == pytest.approx(0.0, abs=1e-10)
    assert bad["nrmse"] == pytest.approx(1.0)  # (0 + 2) / 2
    assert bad["fit_percent/y1"] == pytest.approx(-100.0)


def test_every_channel_has_its_keys_and_names_default_to_y0_y1():
    y_hat = Y + np.array([0.1, -0.05])
    out = metrics.evaluate(Y, y_hat)
    per = {f"{m}/y{j}" for m in ("rmse", "nrmse", "fit_percent", "r2") for j in (0, 1)}
    assert (
        set(out)
        == {
            "rmse",
            "nrmse",
            "fit_percent",
            "r2",
            "n_scored",
            "n_excluded_warmup",
        }
        | per
    )
    named = metrics.evaluate(Y, y_hat, names=("xD", "xB"))
    assert named["rmse/xD"] == out["rmse/y0"] == pytest.approx(0.1)
    assert named["rmse/xB"] == out["rmse/y1"] == pytest.approx(0.05)
    assert named["nrmse/xB"] == pytest.approx(0.05 / SD2)


def test_aggregates_follow_their_declared_definitions():
    y_hat = np.column_stack([Y1 + 0.3 * np.sin(9.0 * T), Y2 - 0.02])
    out = metrics.evaluate(Y, y_hat, names=["a", "b"])
    r = np.array([out["rmse/a"], out["rmse/b"]])
    nr = np.array([out["nrmse/a"], out["nrmse/b"]])
    assert out["rmse"] == pytest.approx(math.sqrt(np.mean(r**2)))
    assert out["nrmse"] == pytest.approx(nr.mean())
    assert out["fit_percent"] == pytest.approx(np.mean(100.0 * (1.0 - nr)))
    assert out["r2"] == pytest.approx(np.mean(1.0 - nr**2))
    assert set(metrics.AGGREGATES) == set(metrics.METRIC_ORDER)
    assert "mean" in metrics.AGGREGATES["fit_percent"].definition
    assert "unit" in metrics.AGGREGATES["rmse"].definition


def test_one_diverged_channel_makes_the_aggregates_infinite():
    y_hat = Y + 0.01
    y_hat[-1, 1] = math.nan
    out = metrics.evaluate(Y, y_hat, names=["x1", "x2"])
    assert out["rmse/x1"] == pytest.approx(0.01)  # the other channel keeps its score
    assert out["rmse/x2"] == out["nrmse/x2"] == math.inf
    assert out["fit_percent/x2"] == out["r2/x2"] == -math.inf
    assert out["rmse"] == out["nrmse"] == math.inf
    assert out["fit_percent"] == out["r2"] == -math.inf


def test_one_channel_scores_exactly_as_before():
    # the values c20364f's evaluate (first channel only) gave, to the last bit
    t = np.linspace(0.0, 10.0, 300)
    y = 3.0 + np.sin(t) + 0.5 * np.cos(3.1 * t)
    y_hat = y + 0.1 * np.sin(7.3 * t) + 0.02
    mask = np.arange(300) % 3 != 0
    want = {
        "rmse": float.fromhex("0x1.2e5d4f09e8bc9p-4"),
        "nrmse": float.fromhex("0x1.93a08b45771bbp-4"),
        "fit_percent": float.fromhex("0x1.68955266375e5p+6"),
        "r2": float.fromhex("0x1.fb073a49a9d0dp-1"),
        "n_scored": 197,
        "n_excluded_warmup": 3,
    }
    for arr in (y, y[:, None]):
        assert {
            k: metrics.evaluate(arr, y_hat, mask, n_warmup=5)[k] for k in want
        } == want
        out = metrics.evaluate(arr, y_hat, mask, n_warmup=5, names=["T"])
        assert {k: out[k] for k in want} == want
        for k in ("rmse", "nrmse", "fit_percent", "r2"):
            assert out[f"{k}/T"] == out[k]


@pytest.mark.parametrize(
    ("names", "match"),
    [
        (["x1"], "1 names for 2 output channels"),
        (["x1", "x2", "x3"], "3 names for 2"),
        (["x1", "x1"], r"repeated channel names \['x1'\]"),
        ("x1", "expected a sequence"),
        (["x1", ""], "non-empty string"),
        (["x1", 2], "non-empty string"),
    ],
)
def test_bad_names_are_one_line_errors(names, match):
    with pytest.raises(ValueError, match=match) as err:
        metrics.evaluate(Y, Y, names=names)
    assert "\n" not in str(err.value)


# ---------------------------------------------------------------------------- the figure


def test_predictions_frame_and_figure_show_every_channel():
    u = np.column_stack([np.sign(np.sin(T)), np.sign(np.cos(2 * T))])
    test = np.arange(T.size) % 2 == 0
    frame = predictions_frame(T, u, Y, Y + 0.1, test)
    assert list(frame.columns) == FRAME_2X2
    np.testing.assert_array_equal(frame["y_pred1"], Y2 + 0.1)
    np.testing.assert_array_equal(frame["u1"], u[:, 1])
    fig = true_vs_predicted(
        frame, y_label=["x1 [m]", "x2 [m]"], u_label=["u1 [V]", "u2 [V]"]
    )
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert labels == ["x1 [m]", "x2 [m]", "u1 [V]", "u2 [V]"]
    with pytest.raises(ValueError, match="1 output labels for 2 output channels"):
        true_vs_predicted(frame, y_label=["x1"], u_label=["u1", "u2"])


def test_siso_frame_keeps_its_columns():
    frame = predictions_frame(T, np.ones(T.size), Y1, Y1, np.ones(T.size, bool))
    assert list(frame.columns) == ["t", "u", "y_true", "y_pred", "test"]
    fig = true_vs_predicted(frame, y_label="T [K]", u_label="qc [l/min]")
    assert [ax.get_ylabel() for ax in fig.axes] == ["T [K]", "qc [l/min]"]
