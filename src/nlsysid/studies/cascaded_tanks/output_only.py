"""kSINDYc from the measured output alone: the upper level as a latent state.

kSINDYc regresses on states and the upper tank's level is not measured. Here it gets
no grey-box estimate of it:

1. **A linear observer** gives a first guess ``x1_hat``: the upper tank linearised, a
   first-order lag of the pump voltage, ``tau x1_hat' = u - x1_hat`` (the level's scale
   is not identifiable from the output, so the lag's unit gain fixes it). The time
   constant ``tau`` is chosen on the estimation record by the **integral form** of the
   lower tank's balance: ``y(t) - y(0) = int_0^t (a sqrt(x1_hat) + b sqrt(y) + c) ds``
   fitted by least squares for each ``tau`` of a grid, the one with the smallest
   residual kept.
2. **kSINDYc** on ``(x1_hat, y)`` (the refined record of
   :func:`~nlsysid.studies.cascaded_tanks.fits.refine_record`'s grid, the measured level
   interpolated), its key terms evaluated with the *default* plant's offsets and
   overflow levels (no fitted value), the λ sweep scored on the output only.
3. **Output error**: the chosen support's coefficients and both initial states are
   refined on the free-run error of the measured level alone
   (:func:`nlsysid.identify.sindy.refine.refine_output_error` through kSINDYc's
   ``refine=True``, ``select_on="output"``): ``x1`` becomes a latent state whose
   trajectory is whatever makes the output fit.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import cumulative_trapezoid
from scipy.interpolate import PchipInterpolator

from nlsysid import methods
from nlsysid.data import Trajectory
from nlsysid.plants.cascaded_tanks import CascadedTanks, sroot
from nlsysid.studies.cascaded_tanks.fits import (
    fine_grid,
    fit_quietly,
    level_states,
    unclipped_mask,
)
from nlsysid.studies.cascaded_tanks.protocol import clipped

#: time constants [s] of the observer tried by the integral-form fit
TAU_GRID = tuple(float(v) for v in np.geomspace(20.0, 2000.0, 25))


def lag_observer(u: NDArray, dt: float, tau: float, x_start: float) -> NDArray:
    """``tau x' = u - x`` under the zero-order-held ``u`` (exact discretisation)."""
    u = np.asarray(u, dtype=float).reshape(-1)
    a = np.exp(-dt / tau)
    x = np.empty(u.size)
    x[0] = x_start
    for k in range(1, u.size):
        x[k] = a * x[k - 1] + (1.0 - a) * u[k - 1]
    return x


def integral_residual(t: NDArray, y: NDArray, x1: NDArray, mask: NDArray) -> float:
    """RMS residual of the lower tank's balance in integral form (module docstring)."""
    feats = np.column_stack([sroot(x1), sroot(y), np.ones_like(y)])
    lhs = y - y[0]
    rhs = cumulative_trapezoid(feats, t, axis=0, initial=0.0)
    coef, *_ = np.linalg.lstsq(rhs[mask], lhs[mask], rcond=None)
    return float(np.sqrt(np.mean((rhs[mask] @ coef - lhs[mask]) ** 2)))


def choose_tau(train: Trajectory) -> tuple[float, list[float]]:
    """The observer's time constant from the estimation record (integral form)."""
    u, y = train.u[:, 0], train.y[:, 0]
    mask = ~clipped(y)
    errs = [
        integral_residual(train.t, y, lag_observer(u, train.dt, tau, u[0]), mask)
        for tau in TAU_GRID
    ]
    return TAU_GRID[int(np.argmin(errs))], errs


def observed_record(
    record: Trajectory, tau: float, n_sub: int, *, level: NDArray | None = None
) -> Trajectory:
    """The record on a grid ``n_sub`` times finer with states ``(x1_hat, level)``:
    ``x1_hat`` the observer's (input only), the level the PCHIP interpolant of
    ``level`` (default the measured output; the test record's free run needs only its
    first value)."""
    t, u = fine_grid(record, n_sub)
    x1 = lag_observer(u[:, 0], record.dt / n_sub, tau, float(record.u[0, 0]))
    lv = record.y[:, 0] if level is None else np.asarray(level, dtype=float)
    x2 = PchipInterpolator(record.t, lv)(t)
    return level_states(record, t, u, np.column_stack([x1, x2]), "observed")


def fit_output_only(
    train: Trajectory, n_sub: int, hyper: dict[str, Any] | None = None
) -> tuple[Any, dict[str, Any]]:
    """kSINDYc from the estimation record's input and measured output (module
    docstring). Returns the fitted model and what the row reports (``tau``, ``x0``:
    the free run's start of the training window, the equations)."""
    tau, _ = choose_tau(train)
    fine = observed_record(train, tau, n_sub)
    kw = {"select_on": "output", "refine": True, "refine_nfev": 30, **(hyper or {})}
    model = methods.get("ksindyc", plant=CascadedTanks(), **kw)
    fit_quietly(model, fine, unclipped_mask(train, n_sub))
    info = {"tau": tau, "x0": fine.x[0].tolist(), "equations": model.equations(4)}
    return model, info
