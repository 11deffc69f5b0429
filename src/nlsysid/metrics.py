"""Metrics, defined once (anchors.md §7). All take time-first ``(N, n_y)`` arrays.

* RMSE in the physical unit of the output (the paper's index, Eq. 53);
* NRMSE = RMSE / std(y_true) (nonlinear_benchmarks convention);
* fit % = 100 (1 - NRMSE) (MATLAB ``compare``);
* R^2 = 1 - NRMSE^2.

A free run that diverged (any non-finite prediction on the scored samples) scores RMSE =
NRMSE = inf, fit % = R^2 = -inf. Warm-up samples (initial condition, NARX lags) are
excluded and counted.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: which direction is better, for plots and "best method" choices
METRIC_ORDER: dict[str, Literal["min", "max"]] = {
    "rmse": "min",
    "nrmse": "min",
    "fit_percent": "max",
    "r2": "max",
}


def _pair(y_true: ArrayLike, y_pred: ArrayLike) -> tuple[NDArray, NDArray]:
    a = np.asarray(y_true, dtype=float)
    b = np.asarray(y_pred, dtype=float)
    a = a[:, None] if a.ndim == 1 else a
    b = b[:, None] if b.ndim == 1 else b
    if a.shape != b.shape:
        raise ValueError(f"y_true {a.shape} and y_pred {b.shape} differ in shape")
    return a, b


def rmse(y_true: ArrayLike, y_pred: ArrayLike) -> NDArray:
    """Root-mean-square error per channel (paper Eq. 53)."""
    a, b = _pair(y_true, y_pred)
    if not np.all(np.isfinite(b)):
        return np.full(a.shape[1], np.inf)
    return np.sqrt(np.mean((a - b) ** 2, axis=0))


def nrmse(y_true: ArrayLike, y_pred: ArrayLike) -> NDArray:
    """RMSE / std(y_true) per channel (population std; inf if y_true is constant)."""
    a, _ = _pair(y_true, y_pred)
    sd = np.std(a, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = rmse(y_true, y_pred) / sd
    return np.where(np.isnan(out), np.inf, out)


def fit_percent(y_true: ArrayLike, y_pred: ArrayLike) -> NDArray:
    """MATLAB-style fit: 100 (1 - ||e|| / ||y - mean(y)||)."""
    return 100.0 * (1.0 - nrmse(y_true, y_pred))


def r2(y_true: ArrayLike, y_pred: ArrayLike) -> NDArray:
    """Coefficient of determination 1 - NRMSE^2 on the free-run prediction."""
    return 1.0 - nrmse(y_true, y_pred) ** 2


def evaluate(
    y_true: ArrayLike,
    y_pred: ArrayLike,
    mask: ArrayLike | None = None,
    *,
    n_warmup: int = 0,
) -> dict[str, float]:
    """All metrics of the first output channel on the scored samples.

    Parameters
    ----------
    y_true, y_pred : array_like (N,) or (N, n_y)
        Measured and predicted (free-run) outputs on the same grid.
    mask : array_like of bool (N,), optional
        Samples to score (the protocol's test samples); default all.
    n_warmup : int
        Leading samples the model took from the measurements; excluded.

    Returns
    -------
    dict
        ``rmse, nrmse, fit_percent, r2, n_scored, n_excluded_warmup``.
    """
    a, b = _pair(y_true, y_pred)
    n = a.shape[0]
    m = np.ones(n, dtype=bool) if mask is None else np.asarray(mask, dtype=bool).copy()
    if m.shape != (n,):
        raise ValueError(f"mask has {m.shape} entries for {n} samples")
    warm = np.zeros(n, dtype=bool)
    warm[: max(0, int(n_warmup))] = True
    excluded = int(np.sum(m & warm))
    m &= ~warm
    if not m.any():
        raise ValueError("no samples left to score after removing the warm-up")
    a, b = a[m], b[m]
    return {
        "rmse": float(rmse(a, b)[0]),
        "nrmse": float(nrmse(a, b)[0]),
        "fit_percent": float(fit_percent(a, b)[0]),
        "r2": float(r2(a, b)[0]),
        "n_scored": int(m.sum()),
        "n_excluded_warmup": excluded,
    }
