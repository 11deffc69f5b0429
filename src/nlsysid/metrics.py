"""Metrics, defined once (anchors.md §7). All take time-first ``(N, n_y)`` arrays.

Per output channel:

* RMSE in the physical unit of the output (the paper's index, Eq. 53);
* NRMSE = RMSE / std(y_true) (nonlinear_benchmarks convention);
* fit % = 100 (1 - NRMSE) (MATLAB ``compare``);
* R^2 = 1 - NRMSE^2.

A channel whose free run diverged (any non-finite prediction of that channel on the
scored samples) scores RMSE = NRMSE = inf, fit % = R^2 = -inf. Warm-up samples (initial
condition, NARX lags) are excluded and counted.

:func:`evaluate` scores every channel and combines them into one value per metric by the
rules of :data:`AGGREGATES` (for one channel: that channel's value, unchanged).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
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
    """Root-mean-square error per channel (paper Eq. 53); inf for a channel with a
    non-finite prediction."""
    a, b = _pair(y_true, y_pred)
    bad = ~np.all(np.isfinite(b), axis=0)
    e = a - b
    e[:, bad] = 0.0  # scored as inf below; zeroed so that no NaN or overflow arises
    out = np.sqrt(np.mean(e**2, axis=0))
    out[bad] = np.inf
    return out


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


def _pooled(v: NDArray) -> float:
    """sqrt(mean(v^2)), scaled by max(v) so that one value gives itself, exactly."""
    top = float(np.max(v))
    if not math.isfinite(top) or top == 0.0:
        return top
    return top * float(np.sqrt(np.mean((v / top) ** 2)))


def _mean(v: NDArray) -> float:
    return float(np.mean(v))


@dataclass(frozen=True)
class Aggregate:
    """How :func:`evaluate` combines the per-channel values of one metric."""

    definition: str
    combine: Callable[[NDArray], float]


#: the declared aggregates of several output channels, one per metric (``definition``
#: is the text the report quotes). A diverged channel makes each of them inf or -inf.
AGGREGATES: dict[str, Aggregate] = {
    "rmse": Aggregate(
        "root of the mean of the squared per-channel RMSEs (pooled); meaningful only "
        "when the channels share a unit (NRMSE and fit % are the unit-free aggregates)",
        _pooled,
    ),
    "nrmse": Aggregate("mean of the per-channel NRMSEs", _mean),
    "fit_percent": Aggregate("mean of the per-channel fit %", _mean),
    "r2": Aggregate("mean of the per-channel R^2", _mean),
}

_PER_CHANNEL: dict[str, Callable[[ArrayLike, ArrayLike], NDArray]] = {
    "rmse": rmse,
    "nrmse": nrmse,
    "fit_percent": fit_percent,
    "r2": r2,
}


def channel_names(n_y: int, names: Sequence[str] | None = None) -> list[str]:
    """The output channels' names: ``names`` checked (unique, non-empty strings, one
    per channel), or ``y0, y1, ...``."""
    if names is None:
        return [f"y{j}" for j in range(n_y)]
    if isinstance(names, str):
        raise ValueError(f"names: expected a sequence of {n_y} names, got {names!r}")
    out = list(names)
    if len(out) != n_y:
        raise ValueError(f"names: {len(out)} names for {n_y} output channels")
    if not all(isinstance(n, str) and n for n in out):
        raise ValueError(f"names: every name must be a non-empty string, got {out!r}")
    if len(set(out)) != len(out):
        dup = sorted({n for n in out if out.count(n) > 1})
        raise ValueError(f"names: repeated channel names {dup}")
    return out


def evaluate(
    y_true: ArrayLike,
    y_pred: ArrayLike,
    mask: ArrayLike | None = None,
    *,
    n_warmup: int = 0,
    names: Sequence[str] | None = None,
) -> dict[str, float]:
    """Every metric of every output channel on the scored samples, and their aggregates.

    Parameters
    ----------
    y_true, y_pred : array_like (N,) or (N, n_y)
        Measured and predicted (free-run) outputs on the same grid.
    mask : array_like of bool (N,), optional
        Samples to score (the protocol's test samples); default all.
    n_warmup : int
        Leading samples the model took from the measurements; excluded.
    names : sequence of str, optional
        One unique name per output channel (a plant's ``output_names``); default
        ``y0, y1, ...``.

    Returns
    -------
    dict
        ``rmse, nrmse, fit_percent, r2`` (the aggregates over the channels,
        :data:`AGGREGATES`; for one channel exactly that channel's values),
        ``n_scored, n_excluded_warmup``, and per channel ``rmse/<name>``,
        ``nrmse/<name>``, ``fit_percent/<name>``, ``r2/<name>``.

    Raises
    ------
    ValueError
        On arrays of different shapes, a mask of the wrong length, no sample left to
        score, or names that are not one unique name per channel.
    """
    a, b = _pair(y_true, y_pred)
    labels = channel_names(a.shape[1], names)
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
    per = {k: fn(a, b) for k, fn in _PER_CHANNEL.items()}
    out: dict[str, float] = {k: AGGREGATES[k].combine(v) for k, v in per.items()}
    out["n_scored"] = int(m.sum())
    out["n_excluded_warmup"] = excluded
    for k, v in per.items():
        out.update({f"{k}/{name}": float(x) for name, x in zip(labels, v, strict=True)})
    return out
