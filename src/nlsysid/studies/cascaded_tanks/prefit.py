"""A fast multi-start pre-fit of the Cascaded Tanks grey-box model and its initial state.

Every simulation of NL2SQ integrates the 1023 input intervals one by one with LSODA, so
NL2SQ is started from this pre-fit: an output-error least-squares fit of the same model
and initial state whose residual and every finite-difference column come from one
batched fixed-step run (:meth:`CascadedTanks.simulate_rk4`).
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
from nlsysid.plants.cascaded_tanks import CascadedTanks
from nlsysid.studies.cascaded_tanks.protocol import clipped

#: a positive parameter is kept within this factor of its start
MAX_FACTOR = 1e6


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


@dataclass(frozen=True)
class Coordinates:
    """The pre-fit's unknowns ``z``: the parameters, then the initial state (2).

    Parameters bounded below by 0 are fitted in log space (scale-free, positive), each
    within :data:`MAX_FACTOR` of its start: one the record cannot identify (an overflow
    level the data never reach) otherwise drifts until ``exp`` overflows to inf, which
    no plant accepts. Offsets and the initial state are fitted as they are (``x1(0) >=
    0`` by a bound).
    """

    names: tuple[str, ...]
    positive: NDArray
    lower: NDArray
    upper: NDArray

    @classmethod
    def of(
        cls, plant: CascadedTanks, names: tuple[str, ...], ref: NDArray
    ) -> Coordinates:
        """Coordinates of ``names`` (start values ``ref``) with the plant's bounds."""
        info = plant.param_info()
        lo = np.array([float(info[n]["bounds"][0]) for n in names] + [0.0, -np.inf])
        hi = np.array([float(info[n]["bounds"][1]) for n in names] + [np.inf, np.inf])
        pos = lo[: len(names)] == 0.0
        log_z = np.r_[pos, False, False]
        span = math.log(MAX_FACTOR)
        with np.errstate(divide="ignore"):
            log_ref = np.log(np.where(pos, ref, 1.0))
            log_hi = np.log(np.where(pos, hi[: len(names)], 1.0))
            lo_z = np.where(log_z, np.r_[log_ref - span, 0.0, 0.0], lo)
            hi_z = np.where(
                log_z, np.r_[np.minimum(log_hi, log_ref + span), 0.0, 0.0], hi
            )
        return cls(names, pos, lo_z, hi_z)

    def params(self, z: NDArray) -> NDArray:
        """The parameter values of ``z`` (n_z,) or of each row of ``z`` (P, n_z)."""
        n, pos = len(self.names), self.positive
        with np.errstate(over="ignore"):
            return np.where(pos, np.exp(np.where(pos, z[..., :n], 0.0)), z[..., :n])

    def pack(self, th: NDArray, x0: NDArray) -> NDArray:
        """``z`` of parameter values ``th`` and initial state ``x0``."""
        pos = self.positive
        return np.concatenate([np.where(pos, np.log(np.where(pos, th, 1.0)), th), x0])


class BatchedResidual:
    """The output error on the masked samples and its finite-difference Jacobian.

    The residual is one column of the batched run, the finite-difference Jacobian one
    run of all the shifted columns; ``least_squares`` asks for the Jacobian at the point
    it has just evaluated, so the residual there is cached.
    """

    def __init__(
        self,
        plant: CascadedTanks,
        coords: Coordinates,
        train: Trajectory,
        mask: NDArray,
        n_sub: int,
    ) -> None:
        self.plant, self.coords, self.mask, self.n_sub = plant, coords, mask, n_sub
        self.u, self.y, self.dt = train.u[:, 0], train.y[:, 0], train.dt
        self._cache: dict[str, NDArray] = {}

    def outputs(self, zs: NDArray) -> NDArray:
        """Clipped outputs (N, P) of the rows of ``zs`` (P, n_z)."""
        n = len(self.coords.names)
        ths = self.coords.params(zs)
        x = self.plant.simulate_rk4(
            self.u,
            zs[:, n:],
            self.dt,
            params={name: ths[:, j] for j, name in enumerate(self.coords.names)},
            n_sub=self.n_sub,
        )
        return np.minimum(x[:, :, 1], self.plant.y_max)

    def residual(self, z: NDArray) -> NDArray:
        """Output error on the masked samples (a diverged sample counts 1e3 V): one
        column (a rejected trust-region step needs no Jacobian)."""
        r = (self.outputs(z[None, :])[:, 0] - self.y)[self.mask]
        self._cache["z"] = z.copy()
        self._cache["out"] = r
        return np.where(np.isfinite(r), r, 1e3)

    def jacobian(self, z: NDArray) -> NDArray:
        """Forward-difference Jacobian of :meth:`residual` (its base point reused)."""
        if "z" not in self._cache or not np.array_equal(self._cache["z"], z):
            self.residual(z)
        eps = 1e-6 * np.maximum(np.abs(z), 1.0)
        zs = np.tile(z, (z.size, 1))
        zs[np.arange(z.size), np.arange(z.size)] += eps
        out = (self.outputs(zs) - self.y[:, None])[self.mask]
        j = (out - self._cache["out"][:, None]) / eps
        return np.where(np.isfinite(j), j, 0.0)


def _start(
    k: int,
    ref: NDArray,
    x0_ref: NDArray,
    positive: NDArray,
    spread: float,
    rng: np.random.Generator,
) -> tuple[NDArray, NDArray]:
    """Start ``k``: the plant's values (k = 0), else a seeded perturbation of them."""
    th = ref.copy()
    x0 = x0_ref.copy()
    if k > 0:
        g = rng.standard_normal(len(ref) + 1)
        th = np.where(positive, th * np.exp(spread * g[:-1]), th + spread * g[:-1])
        x0[0] = x0[0] * math.exp(spread * g[-1])
    return th, x0


def prefit_greybox(
    train: Trajectory,
    *,
    plant: CascadedTanks | None = None,
    mask: NDArray | None = None,
    params: Sequence[str] | None = None,
    n_starts: int = 4,
    spread: float = 0.5,
    max_nfev: int = 60,
    n_sub: int = 4,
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
    y = train.y[:, 0]
    m = ~clipped(y) if mask is None else np.asarray(mask, dtype=bool)
    rng = np.random.default_rng(random_state)
    ref = np.array([float(plant.params[n]) for n in names])
    coords = Coordinates.of(plant, names, ref)
    problem = BatchedResidual(plant, coords, train, m, n_sub)
    # the upper tank's level is not measured: it starts at the steady state of the
    # first input
    x0_ref = np.array([float(plant.steady_state(train.u[0])[0]), y[0]])
    starts: list[dict[str, Any]] = []
    best: tuple[float, NDArray] | None = None
    for k in range(int(n_starts)):
        th, x0 = _start(k, ref, x0_ref, coords.positive, spread, rng)
        z0 = np.clip(coords.pack(th, x0), coords.lower + 1e-9, coords.upper - 1e-9)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = least_squares(
                problem.residual,
                z0,
                jac=problem.jacobian,
                method="trf",
                bounds=(coords.lower, coords.upper),
                x_scale="jac",
                max_nfev=int(max_nfev),
            )
        starts.append(
            {
                "start": k,
                "initial": dict(zip(names, map(float, th), strict=True)),
                "final": dict(zip(names, map(float, coords.params(r.x)), strict=True)),
                "x0": r.x[len(names) :].tolist(),
                "cost": float(r.cost),
                "nfev": int(r.nfev),
            }
        )
        if best is None or r.cost < best[0]:
            best = (float(r.cost), r.x)
    assert best is not None
    th_f, x0_f = coords.params(best[1]), best[1][len(names) :]
    fitted = plant.replace(
        **dict(zip(names, map(float, th_f), strict=True)), x0=tuple(map(float, x0_f))
    )
    rmse = float(np.sqrt(2.0 * best[0] / max(int(m.sum()), 1)))
    return PrefitResult(fitted, x0_f, rmse, starts, time.perf_counter() - t0)
