"""The Cascaded Tanks study: every method on measured data, under the benchmark's protocol.

Protocol (Schoukens, Mattsson, Wigren, Noël 2016; ``shared/data/README.md``)
----------------------------------------------------------------------------
* Train on the estimation record (1024 samples, Ts = 4 s) only; nothing of the test
  record's output is used by any fit or choice.
* Simulate the test record **freely** under its input. Both records start from the same
  unknown state, so the initial condition is estimated on the estimation record and used
  for both: the grey-box model's estimated ``x(0)``; for the NARX models (ARX, N3ARX) the
  first lagged outputs of the estimation record stand in for the test record's.
* Score the RMSE [V] over all 1024 test samples (the benchmark's figure of merit) and over
  the last 974 (``nonlinear-benchmarks`` 1.0.1 skips ``n_init = 50``), from the same
  simulation, beside the published numbers and the train-mean predictor.

Methods and how each meets measured data
----------------------------------------
* **NL2SQ** (:class:`nlsysid.identify.nl2sq.NL2SQ`) on the grey-box plant
  :class:`nlsysid.plants.cascaded_tanks.CascadedTanks` with ``estimate_x0=True``. Its
  residual is ``C x`` (linear output map), so the samples where the sensor clips (y at
  10 V) are left out of its training mask (there the model's level may exceed 10 V); its
  free run applies the plant's clip. Every simulation of NL2SQ integrates the 1023 input
  intervals one by one with LSODA (seconds per residual), so it is started from a
  **pre-fit**: a multi-start least-squares fit of the same model and initial state with a
  vectorised fixed-step RK4 simulator (:func:`prefit_greybox`, all finite-difference
  columns in one pass), which NL2SQ then polishes.
* **kSINDYc / SINDYc** regress on states, and the upper tank is not measured. They get an
  *estimated* state: ``x1`` from the free run of the NL2SQ-fitted grey-box model (an open
  loop observer), ``x2`` the measured level. The input changes at every sample, and the
  methods differentiate per input segment, so the record is refined to ``n_sub`` points
  per sample: ``u`` held (exact zero-order hold), ``x1`` from the grey-box run on the
  fine grid, ``x2`` a monotone cubic (PCHIP) interpolant of the measured level (the level
  is continuously differentiable: its derivative does not depend on ``u``). Samples
  within one interval of a clipped measurement are not trained on. kSINDYc's key terms
  ``sqrt(x1)``, ``sqrt(x2 + h0)``, the spills ``q1(x1)``, ``q2(x2)`` are evaluated with the
  fitted plant's offsets and overflow levels. The test free run starts from the grey-box
  estimate of the initial state.
* **ARX / N3ARX** on the estimation record's ``(u, y)`` directly.

Δ0 (CANM) is computed on the fitted grey-box plant around its operating point: the steady
state under the estimation record's mean input, with a step to it from one standard
deviation below and a PRBS over mean ± one standard deviation.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from nlsysid.data import Trajectory
from nlsysid.io import BenchmarkData
from nlsysid.plants.cascaded_tanks import CascadedTanks, batch_rhs

#: published test RMSE [V] of free-run simulation (data README; the benchmark's papers)
PUBLISHED: tuple[dict[str, Any], ...] = (
    {"model": "best linear approximation (BLA)", "rmse": 0.757},
    {"model": "polynomial nonlinear state space (PNLSS)", "rmse": 0.450},
    {"model": "NLSS2", "rmse": 0.343},
    {"model": "3rd-degree Volterra (transient removed)", "rmse": 0.54},
    {"model": "ARX(2,2), least squares, simulated", "rmse": 0.70, "note": "about 0.70-0.72"},
    {"model": "train-mean predictor", "rmse": 2.13},
)
#: the bar to beat (PNLSS)
PNLSS_RMSE = 0.450
#: a measured level counts as clipped at or above this [V] (the sensor clips at 10 V)
CLIP_LEVEL = 9.99
#: methods of the study, in table order
METHODS = ("nl2sq", "ksindyc", "sindyc", "n3arx", "arx")


# ---------------------------------------------------------------------- helpers


def clipped(y: NDArray, level: float = CLIP_LEVEL) -> NDArray:
    """Boolean mask of samples where the level sensor clips (``y >= level``)."""
    return np.asarray(y, dtype=float).reshape(len(y), -1)[:, 0] >= level


def rmse_pair(y_true: NDArray, y_pred: NDArray, n_init: int = 50) -> tuple[float, float]:
    """RMSE over all samples and over ``[n_init:]`` (inf if the prediction diverged)."""
    a = np.asarray(y_true, dtype=float).reshape(-1)
    b = np.asarray(y_pred, dtype=float).reshape(-1)
    if not np.all(np.isfinite(b)):
        return math.inf, math.inf
    e = a - b
    return float(np.sqrt(np.mean(e**2))), float(np.sqrt(np.mean(e[n_init:] ** 2)))


# ---------------------------------------------------------------------- fast pre-fit


def simulate_rk4(
    plant: CascadedTanks,
    u: NDArray,
    x0: NDArray,
    dt: float,
    *,
    params: dict[str, NDArray] | None = None,
    n_sub: int = 8,
) -> NDArray:
    """Fixed-step RK4 free run of the grey-box model, for many parameter sets at once.

    Parameters
    ----------
    plant : CascadedTanks
        Parameters not in ``params`` (and ``overflow``).
    u : ndarray (N,) or (N, 1)
        Input, zero-order held over each interval.
    x0 : ndarray (2,) or (P, 2)
        Initial states.
    dt : float
        Sample time.
    params : dict of name -> ndarray (P,), optional
        Per-column parameter values.
    n_sub : int
        RK4 steps per sample interval (8: 0.5 s at Ts = 4 s, well inside the stability
        limit of the 1/s weirs).

    Returns
    -------
    ndarray (N, P, 2)
        States on the sample grid (before the clip).
    """
    u = np.asarray(u, dtype=float).reshape(-1)
    x0 = np.atleast_2d(np.asarray(x0, dtype=float))
    n_cols = x0.shape[0]
    p: dict[str, Any] = dict(plant.params)
    for k, v in (params or {}).items():
        v = np.asarray(v, dtype=float)
        p[k] = v
        n_cols = max(n_cols, v.size)
    x1 = np.broadcast_to(x0[:, 0], (n_cols,)).astype(float)
    x2 = np.broadcast_to(x0[:, 1], (n_cols,)).astype(float)
    h = dt / n_sub
    out = np.empty((u.size, n_cols, 2))
    ov = plant.overflow

    def f(a: NDArray, b: NDArray, uk: float) -> tuple[NDArray, NDArray]:
        return batch_rhs(p, a, b, uk, overflow=ov)

    with np.errstate(all="ignore"):
        for k, uk in enumerate(u.tolist()):
            out[k, :, 0] = x1
            out[k, :, 1] = x2
            for _ in range(n_sub):
                a1, a2 = f(x1, x2, uk)
                b1, b2 = f(x1 + 0.5 * h * a1, x2 + 0.5 * h * a2, uk)
                c1, c2 = f(x1 + 0.5 * h * b1, x2 + 0.5 * h * b2, uk)
                d1, d2 = f(x1 + h * c1, x2 + h * c2, uk)
                x1 = x1 + h / 6.0 * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
                x2 = x2 + h / 6.0 * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
    return out


@dataclass
class PrefitResult:
    """Outcome of :func:`prefit_greybox`.

    Attributes
    ----------
    plant : CascadedTanks
        The plant with the fitted parameters and ``x0`` the fitted initial state.
    x0 : ndarray (2,)
        Estimated initial state.
    rmse : float
        Training RMSE [V] on the fitted samples.
    starts : list of dict
        Per start: initial values, final cost, evaluations.
    seconds : float
        Wall time.
    """

    plant: CascadedTanks
    x0: NDArray
    rmse: float
    starts: list[dict[str, Any]] = field(default_factory=list)
    seconds: float = 0.0


def prefit_greybox(
    train: Trajectory,
    *,
    plant: CascadedTanks | None = None,
    mask: NDArray | None = None,
    params: Sequence[str] | None = None,
    n_starts: int = 4,
    spread: float = 0.5,
    max_nfev: int = 60,
    n_sub: int = 8,
    random_state: Any = 0,
) -> PrefitResult:
    """Multi-start output-error fit of the grey-box parameters and the initial state.

    Parameters
    ----------
    train : Trajectory
        Estimation record (``u``, ``y``; uniform grid).
    plant : CascadedTanks, optional
        Structure and start values (default ``CascadedTanks()``).
    mask : ndarray of bool, optional
        Samples whose residual counts (default: those where the sensor does not clip).
    params : sequence of str, optional
        Estimated parameters (default ``plant.greybox_params``).
    n_starts : int
        Starts: the plant's values, then ``n_starts - 1`` seeded perturbations (factor
        ``exp(spread * N(0, 1))`` on positive parameters, ``+- spread`` V on offsets).
    spread : float
        Size of the perturbations.
    max_nfev : int
        Function evaluations per start (trust-region reflective, scipy).
    n_sub : int
        RK4 steps per sample.
    random_state : int, Generator or None
        Seed of the perturbations.

    Returns
    -------
    PrefitResult
    """
    t0 = time.perf_counter()
    plant = CascadedTanks() if plant is None else plant
    names = tuple(plant.greybox_params if params is None else params)
    info = plant.param_info()
    dt = train.dt
    u = train.u[:, 0]
    y = train.y[:, 0]
    m = ~clipped(y) if mask is None else np.asarray(mask, dtype=bool)
    rng = np.random.default_rng(random_state)
    lo = np.array([max(float(info[n]["bounds"][0]), -np.inf) for n in names] + [0.0, -np.inf])
    hi = np.array([float(info[n]["bounds"][1]) for n in names] + [np.inf, np.inf])
    # positive parameters are fitted in log space (scale-free); offsets and x0 as they are
    pos = np.array([np.isfinite(v) and v >= 0 for v in lo[: len(names)]])
    ref = np.array([float(plant.params[n]) for n in names])

    def unpack(z: NDArray) -> tuple[NDArray, NDArray]:
        th = np.where(pos, np.exp(np.where(pos, z[: len(names)], 0.0)), z[: len(names)])
        return th, z[len(names) :]

    def pack(th: NDArray, x0: NDArray) -> NDArray:
        return np.concatenate([np.where(pos, np.log(np.where(pos, th, 1.0)), th), x0])

    def run(zs: NDArray) -> NDArray:
        # zs (P, n_z) -> outputs (N, P)
        ths = np.where(pos, np.exp(np.where(pos, zs[:, : len(names)], 0.0)), zs[:, : len(names)])
        x0s = zs[:, len(names) :]
        x = simulate_rk4(
            plant, u, x0s, dt, params={n: ths[:, j] for j, n in enumerate(names)}, n_sub=n_sub
        )
        return np.minimum(x[:, :, 1], plant.y_max)

    def res(z: NDArray) -> NDArray:
        r = (run(z[None, :])[:, 0] - y)[m]
        return np.where(np.isfinite(r), r, 1e3)

    def jac(z: NDArray) -> NDArray:
        eps = 1e-6 * np.maximum(np.abs(z), 1.0)
        zs = np.tile(z, (z.size + 1, 1))
        zs[np.arange(1, z.size + 1), np.arange(z.size)] += eps
        out = run(zs)
        j = (out[:, 1:] - out[:, [0]]) / eps
        j = j[m]
        return np.where(np.isfinite(j), j, 0.0)

    # start of the initial state: the measured level, and the upper tank at the steady
    # state of the first input (its level is not measured)
    x1_start = float(plant.steady_state(train.u[0])[0])
    x0_ref = np.array([x1_start, y[0]])
    starts: list[dict[str, Any]] = []
    best: tuple[float, NDArray] | None = None
    for k in range(int(n_starts)):
        th = ref.copy()
        x0 = x0_ref.copy()
        if k > 0:
            g = rng.standard_normal(len(names) + 1)
            th = np.where(pos, th * np.exp(spread * g[:-1]), th + spread * g[:-1])
            x0[0] = x0[0] * math.exp(spread * g[-1])
        z0 = pack(th, x0)
        lo_z = np.where(np.r_[pos, False, False], -np.inf, lo)
        hi_z = np.where(np.r_[pos, False, False], np.log(np.where(np.r_[pos, False, False], np.maximum(hi, 1e-300), 1.0)), hi)
        z0 = np.clip(z0, lo_z + 1e-9, hi_z - 1e-9)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = least_squares(
                res, z0, jac=jac, method="trf", bounds=(lo_z, hi_z), x_scale="jac",
                max_nfev=int(max_nfev),
            )
        th_f, x0_f = unpack(r.x)
        starts.append(
            {
                "start": k,
                "initial": dict(zip(names, map(float, th), strict=True)),
                "final": dict(zip(names, map(float, th_f), strict=True)),
                "x0": x0_f.tolist(),
                "cost": float(r.cost),
                "nfev": int(r.nfev),
            }
        )
        if best is None or r.cost < best[0]:
            best = (float(r.cost), r.x)
    assert best is not None
    th_f, x0_f = unpack(best[1])
    fitted = plant.replace(**dict(zip(names, map(float, th_f), strict=True)), x0=tuple(map(float, x0_f)))
    rmse = float(np.sqrt(2.0 * best[0] / max(int(m.sum()), 1)))
    return PrefitResult(fitted, x0_f, rmse, starts, time.perf_counter() - t0)
