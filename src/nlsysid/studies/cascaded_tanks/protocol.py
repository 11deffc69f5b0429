"""The Cascaded Tanks benchmark's protocol: published numbers, the sensor clip, scoring.

The figure of merit is the RMSE [V] of a free-run simulation over all 1024 test samples
from a state estimated without test outputs; ``nonlinear-benchmarks`` instead hands the
model its ``n_init`` (50) first test samples to initialise the state
(:mod:`~nlsysid.studies.cascaded_tanks.initial_state`) and scores the samples after
them. :func:`rmse_scores` gives both RMSEs of one simulation (from
:func:`nlsysid.metrics.evaluate`); the study scores each on its own simulation.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nlsysid.metrics import evaluate

#: published test RMSE [V] of free-run simulation (data README; the benchmark's papers)
PUBLISHED: tuple[dict[str, Any], ...] = (
    {"model": "best linear approximation (BLA)", "rmse": 0.757},
    {"model": "polynomial nonlinear state space (PNLSS)", "rmse": 0.450},
    {"model": "NLSS2", "rmse": 0.343},
    {"model": "3rd-degree Volterra (transient removed)", "rmse": 0.54},
    {
        "model": "ARX(2,2), least squares, simulated",
        "rmse": 0.70,
        "note": "about 0.70-0.72",
    },
    {"model": "train-mean predictor", "rmse": 2.13},
    # the lowest published figures and the baselines of Champneys et al., "Baseline
    # results for selected nonlinear system identification benchmarks" (arXiv
    # 2405.10779), as issue 26 quotes them (not re-read here)
    {"model": "grey box, Rogers, Holmes, Cross, Worden (IMAC 2017)", "rmse": 0.18},
    {"model": "grey box, Worden et al. (2018)", "rmse": 0.191},
    {"model": "CT-SUBNET (as published)", "rmse": 0.306},
    {"model": "GRU (Champneys et al.)", "rmse": 0.396},
    {"model": "pNARX (Champneys et al.)", "rmse": 0.413},
    {"model": "LSTM (Champneys et al.)", "rmse": 0.490},
    {"model": "GP-NARX (Champneys et al.)", "rmse": 0.622},
    {"model": "LTI-ARX (Champneys et al.)", "rmse": 0.685},
)
#: the bar to beat (PNLSS)
PNLSS_RMSE = 0.450
#: the lowest published figure (Rogers et al. 2017's grey box, as issue 26 quotes it)
TARGET_RMSE = 0.18
#: a measured level counts as clipped at or above this [V] (the sensor clips at 10 V)
CLIP_LEVEL = 9.99
#: the ``nonlinear-benchmarks`` state-initialisation window of the test record
N_INIT = 50


def clipped(y: ArrayLike, level: float = CLIP_LEVEL) -> NDArray:
    """Boolean mask of samples where the level sensor clips (``y >= level``)."""
    return np.asarray(y, dtype=float).reshape(len(y), -1)[:, 0] >= level  # type: ignore[arg-type]


def rmse_scores(
    y_true: ArrayLike, y_pred: ArrayLike, n_init: int = N_INIT
) -> tuple[float, float]:
    """RMSE over all samples and over ``[n_init:]`` (both inf if the free run diverged
    anywhere, the warm-up window included)."""
    full = evaluate(y_true, y_pred)["rmse"]
    if not math.isfinite(full):
        return math.inf, math.inf
    return full, evaluate(y_true, y_pred, n_warmup=n_init)["rmse"]
