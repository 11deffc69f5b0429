"""The hybrid grey box: the fitted physical model plus a sparse learned correction.

The correction is an additive term ``c . phi(x, u)`` of the lower tank's balance ``x2'``
on a small polynomial library (:data:`~nlsysid.plants.tanks_rk4.CORRECTION_TERMS`),
kSINDYc-style sparse, with its coefficients fitted by **output error** (the free-run
error of the estimation record, through the sensor's clip) with the physical parameters
held at the grey box's values. Output error, not a regression on the residual derivative:
the upper level is not measured and the lower one is sampled every 4 s with noise, so a
derivative residual would be biased by the state estimate; the benchmark scores free runs.

Sparsity by backward elimination: all terms are fitted, the one with the smallest
contribution (``|c_j| rms(phi_j)``) is dropped and the rest refitted, down to none. How
many terms to keep is chosen on the estimation record only: each support is fitted on its
first :data:`SPLIT` samples and scored by the free run over the rest (the chronological
tail holds the second overflow). The chosen support is then refitted on the whole record.
Only the estimation record's samples are ever passed in.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from nlsysid.data import Trajectory
from nlsysid.plants.cascaded_tanks import CascadedTanks
from nlsysid.plants.tanks_rk4 import CORRECTION_TERMS
from nlsysid.studies.cascaded_tanks.prefit import Coordinates

#: estimation samples the supports are fitted on when choosing the support size
SPLIT = 716
#: RK4 steps per sample of the fits (the physical pre-fit's)
N_SUB = 4
#: unit of the fitted correction coefficients [V/s per unit of the term]
COEF_UNIT = 1e-3


@dataclass
class HybridResult:
    """Outcome of :func:`fit_hybrid`.

    Attributes
    ----------
    plant : CascadedTanks
        The physical model (held).
    correction : ndarray (7,)
        Coefficients of the correction on :data:`CORRECTION_TERMS` (0: dropped).
    x0 : ndarray (2,)
        Initial state refitted with the correction.
    train_rmse : float
        Free-run RMSE [V] on the estimation record.
    path : list of dict
        Per support size: the terms, the validation RMSE on the tail.
    """

    plant: CascadedTanks
    correction: NDArray
    x0: NDArray
    train_rmse: float
    path: list[dict[str, Any]] = field(default_factory=list)

    def terms(self) -> dict[str, float]:
        """The active correction terms and their coefficients."""
        return {
            n: float(c)
            for n, c in zip(CORRECTION_TERMS, self.correction, strict=True)
            if c != 0.0
        }

    def outputs(self, u: NDArray, dt: float, x0: NDArray, n_sub: int = 16) -> NDArray:
        """Clipped free-run output of the hybrid model under ``u`` from ``x0``."""
        x = self.plant.simulate_rk4(u, x0, dt, n_sub=n_sub, correction=self.correction)
        return np.minimum(x[:, 0, 1], self.plant.y_max)


def _features_rms(x: NDArray, u: NDArray) -> NDArray:
    """RMS of each correction term along a state trajectory (the contribution scale)."""
    x1, x2 = x[:, 0], x[:, 1]
    cols = [np.ones_like(x1), u, x1, x2, x1**2, x2**2, x1 * x2]
    return np.sqrt(np.mean(np.column_stack(cols) ** 2, axis=0))


def _fit_support(
    plant: CascadedTanks,
    names: tuple[str, ...],
    rec: tuple[NDArray, NDArray, float],
    active: NDArray,
    start: tuple[CascadedTanks, NDArray, NDArray],
    max_nfev: int,
) -> tuple[CascadedTanks, NDArray, NDArray]:
    """Output-error fit of the physical parameters ``names``, the active correction
    coefficients and ``x0`` on the record ``rec = (u, y, dt)``, from ``start = (plant,
    correction, x0)``; returns the three fitted."""
    u, y, dt = rec
    start_plant, c0, x0 = start
    idx = np.flatnonzero(active)
    ref = np.array([float(start_plant.params[k]) for k in names])
    coords = Coordinates.of(plant, names, ref)
    n = len(names)

    def unpack(zs: NDArray) -> tuple[dict[str, NDArray], NDArray, NDArray]:
        ths = coords.params(zs[:, : n + 2])
        c = np.zeros((zs.shape[0], len(CORRECTION_TERMS)))
        c[:, idx] = zs[:, n + 2 :] * COEF_UNIT
        return {k: ths[:, j] for j, k in enumerate(names)}, zs[:, n : n + 2], c

    def outputs(zs: NDArray) -> NDArray:
        p, xs, c = unpack(zs)
        x = plant.simulate_rk4(u, xs, dt, params=p, n_sub=N_SUB, correction=c)
        return np.minimum(x[:, :, 1], plant.y_max)

    def resid(z: NDArray) -> NDArray:
        r = outputs(z[None, :])[:, 0] - y
        return np.where(np.isfinite(r), r, 1e3)

    def jac(z: NDArray) -> NDArray:
        eps = 1e-6 * np.maximum(np.abs(z), 1.0)
        zs = np.tile(z, (z.size + 1, 1))
        zs[np.arange(1, z.size + 1), np.arange(z.size)] += eps
        out = outputs(zs)
        j = (out[:, 1:] - out[:, [0]]) / eps
        return np.where(np.isfinite(j), j, 0.0)

    z0 = np.r_[coords.pack(ref, np.asarray(x0, float)), c0[idx] / COEF_UNIT]
    lo = np.r_[coords.lower, np.full(idx.size, -np.inf)]
    hi = np.r_[coords.upper, np.full(idx.size, np.inf)]
    z0 = np.clip(z0, lo + 1e-9, hi - 1e-9)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = least_squares(
            resid, z0, jac=jac, bounds=(lo, hi), x_scale="jac", max_nfev=int(max_nfev)
        )
    p, xs, c = unpack(res.x[None, :])
    fitted = plant.replace(**{k: float(v[0]) for k, v in p.items()})
    return fitted, c[0], xs[0]


def _rmse(a: NDArray, b: NDArray) -> float:
    e = a - b
    return float(np.sqrt(np.mean(e**2))) if np.all(np.isfinite(e)) else np.inf


def fit_hybrid(
    plant: CascadedTanks,
    x0: NDArray,
    train: Trajectory,
    *,
    params: tuple[str, ...] = (),
    max_nfev: int = 40,
    split: int = SPLIT,
) -> HybridResult:
    """The hybrid grey box on the estimation record ``train`` (module docstring).

    Parameters
    ----------
    plant : CascadedTanks
        The fitted physical model (the start).
    x0 : ndarray (2,)
        Its estimated initial state (the start of the refit).
    train : Trajectory
        The estimation record (nothing else is read).
    params : tuple of str
        Physical parameters refitted with the correction (default none: held).
    max_nfev : int
        Residual evaluations per support fit (a count, not a clock).
    split : int
        Samples the supports are fitted on when choosing how many terms to keep.
    """
    u, y, dt = train.u[:, 0], train.y[:, 0], float(train.dt)
    n = u.size
    split = int(min(max(split, 2), n - 1))
    x_phys = plant.simulate_rk4(u, x0, dt, n_sub=N_SUB)[:, 0, :]
    rms = _features_rms(x_phys, u)
    active = np.ones(len(CORRECTION_TERMS), dtype=bool)
    start = (plant, np.zeros(len(CORRECTION_TERMS)), np.asarray(x0, dtype=float))
    head = (u[:split], y[:split], dt)
    path: list[dict[str, Any]] = []
    while True:
        got = _fit_support(plant, params, head, active, start, max_nfev)
        x = got[0].simulate_rk4(u, got[2], dt, n_sub=N_SUB, correction=got[1])
        val = _rmse(np.minimum(x[:, 0, 1], plant.y_max)[split:], y[split:])
        path.append({"active": active.copy(), "validation_rmse": val})
        if not active.any():
            break
        # drop the term that contributes least, then refit the rest (from the start)
        c = got[1]
        weakest = np.flatnonzero(active)[np.argmin((np.abs(c) * rms)[active])]
        active[weakest] = False
    best = min(path, key=lambda p: (p["validation_rmse"], int(p["active"].sum())))
    fitted, c_f, x_f = _fit_support(
        plant, params, (u, y, dt), best["active"], start, max_nfev
    )
    x = fitted.simulate_rk4(u, x_f, dt, n_sub=N_SUB, correction=c_f)[:, 0, 1]
    for p in path:
        p["terms"] = [
            t for t, a in zip(CORRECTION_TERMS, p["active"], strict=True) if a
        ]
        del p["active"]
        if not np.isfinite(p["validation_rmse"]):  # a diverged support (JSON: null)
            p["validation_rmse"] = None
    return HybridResult(fitted, c_f, x_f, _rmse(np.minimum(x, plant.y_max), y), path)
