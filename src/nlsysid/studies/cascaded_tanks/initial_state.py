"""The ``nonlinear-benchmarks`` score: the state from the first ``n_init`` test samples.

``nonlinear-benchmarks`` hands a model the first ``n_init = 50`` test samples (input and
output) to initialise its state and scores the free run from sample ``n_init`` on. Here a
state-space model's initial state is the least-squares fit of its free run to those
``n_init`` measured levels (both states: the upper level is not measured, the lower one
is noisy); a NARX model takes its lagged outputs from them. Only the window is passed
in, so nothing after it can reach the state.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from nlsysid.plants.cascaded_tanks import CascadedTanks

#: residual evaluations of the window fit (two unknowns)
WINDOW_NFEV = 60


def fit_window_state(
    outputs: Callable[[NDArray], NDArray],
    y_window: ArrayLike,
    x0_start: ArrayLike,
    *,
    max_nfev: int = WINDOW_NFEV,
) -> NDArray:
    """The initial state whose free run best fits the window's measured output.

    Parameters
    ----------
    outputs : callable
        ``outputs(x0)`` -> the model's output (n_init,) over the window from ``x0``.
    y_window : array_like (n_init,)
        The measured output of the window (and nothing after it).
    x0_start : array_like (n_x,)
        Start of the search (e.g. the estimation record's initial state).
    max_nfev : int
        Residual evaluations (a count, not a clock).

    Returns
    -------
    ndarray (n_x,)
        The fitted initial state (levels kept >= 0).
    """
    y = np.asarray(y_window, dtype=float).reshape(-1)
    x0 = np.maximum(np.asarray(x0_start, dtype=float), 0.0)

    def resid(z: NDArray) -> NDArray:
        r = np.asarray(outputs(z), dtype=float).reshape(-1) - y
        return np.where(np.isfinite(r), r, 1e3)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = least_squares(
            resid,
            x0,
            bounds=(np.zeros(x0.size), np.full(x0.size, np.inf)),
            max_nfev=int(max_nfev),
            diff_step=1e-4,
        )
    return np.asarray(res.x, dtype=float)


def rk4_outputs(
    plant: CascadedTanks,
    u_window: ArrayLike,
    dt: float,
    *,
    correction: ArrayLike | None = None,
    n_sub: int = 8,
) -> Callable[[NDArray], NDArray]:
    """``outputs(x0)`` of :func:`fit_window_state` for a (hybrid) grey box: its clipped
    RK4 free run over the window's input."""
    u = np.asarray(u_window, dtype=float).reshape(-1)

    def outputs(x0: NDArray) -> NDArray:
        x = plant.simulate_rk4(u, x0, dt, n_sub=n_sub, correction=correction)
        return np.minimum(x[:, 0, 1], plant.y_max)

    return outputs
