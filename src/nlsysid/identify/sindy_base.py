"""The pipeline kSINDYc and SINDYc share (paper §3.1, Algorithm 1, Eqs. 11-17).

One fit is

1. **Derivatives from training samples only, per input segment.** Under zero-order hold
   the state is smooth between input switches and its derivative jumps at a switch, so a
   stencil across a switch is wrong by O(1). The record is cut into the intervals on which
   ``u`` is constant (:func:`nlsysid.simulate.switch_segments`); on each, pysindy's
   ``FiniteDifference(order=fd_order)`` (default 4; non-uniform formula) runs on the
   *training* samples of the interval, plus the first sample after it (``x`` is
   continuous there, so it ends the same smooth arc). Test samples are never read. The
   paper protocol's random 70 % makes the sub-grid non-uniform, which pysindy's
   non-uniform stencils handle. Why plain finite differences: the simulated records are
   noise-free, where a 4th-order stencil is accurate to ~1e-8 relative and smoothing only
   biases; for noisy data ``differentiation="smoothed_fd"`` applies pysindy's
   ``SmoothedFiniteDifference`` (Savitzky-Golay, window up to 11) per segment, evaluating
   the library on the smoothed states as pysindy does (Savitzky-Golay assumes a uniform
   grid: on the random sub-grid it is an approximation).
2. **Library** Θ(x, u) on those samples (physical units), and a check that it is finite
   and that there are at least as many samples as columns.
3. **Scaling** (``scaling=True``; the variables span 1e-10 to 1e10). Every column of Θ is
   divided by its RMS over the training samples and every derivative by its RMS
   (equivalently: time made dimensionless per equation by ``τ_i = rms(x_i)/rms(dx_i/dt)``),
   and the rows by ``sqrt(n)``. Scaling is a pure multiplication per column, so the
   sparsity pattern is that of the physical terms (no centring, which would split
   ``Ca exp(-E/RT)`` into two columns). A scaled coefficient is then the RMS contribution
   of its term to its equation in units of the equation's RMS derivative, which makes one
   λ ∈ (0, 10] meaningful for every plant and equation, and ``alpha`` a relative ridge.
   Coefficients are mapped back to physical units (``coef_``) for printing and simulation.
4. **STLSQ** (Eq. 17; pysindy ``STLSQ(threshold=λ, alpha, max_iter, unbias=True)``: ridge
   sweeps with hard thresholding, then OLS on the support).
5. **λ sweep** (Algorithm 1): a coarse log-spaced grid on (lambda_min, lambda_max] ⊂ (0, 10],
   then a fine log-spaced grid between the neighbours of the best coarse value. Each
   distinct support (same support ⇒ same OLS coefficients, so it is simulated once) is
   scored by its **free-run simulation error on the training samples**: simulated from
   the first training sample's state under the record's input, RMSE per state divided
   by the state's training std, averaged (``select_on="states"``; ``"output"`` uses the
   measured outputs only). λ is the sparsest candidate within ``parsimony`` (relative)
   plus 1e-3 (absolute, i.e. 0.1 % of a std) of the smallest error; ties go to larger λ.
   ``threshold`` fixes λ and skips the sweep.
6. **Free run** with our own right-hand side ``dx/dt = Ξ θ(x, u)`` (vectorised monomial
   evaluation of the active columns only; Jacobian by one batched forward difference),
   integrated by :func:`nlsysid.simulate.integrate_zoh` (exact zero-order hold, LSODA),
   stopped as ``"diverged"`` when a state leaves ``bound_factor`` (100) training ranges,
   when the solver fails, after ``max_seconds`` of wall clock, or after a deterministic
   budget of right-hand-side evaluations (so a divergent model stops in bounded time and
   the same seed gives the same result).
"""

from __future__ import annotations

import math
import time
import warnings
from abc import abstractmethod
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import pysindy as ps
from numpy.typing import NDArray
from threadpoolctl import threadpool_limits

from nlsysid.data import Trajectory
from nlsysid.identify.base import IdentificationError, Identifier
from nlsysid.identify.libraries import Monomials, key_term_values
from nlsysid.simulate import integrate_zoh, switch_segments

if TYPE_CHECKING:
    from pysindy.feature_library.base import BaseFeatureLibrary

    from nlsysid.plants.base import Plant

DIFFERENTIATIONS = ("fd", "smoothed_fd")
#: absolute slack of the parsimony rule, in units of a state's training std
_PARSIMONY_ABS = 1e-3
#: right-hand-side evaluations allowed per sample of a free run (plus a fixed allowance)
_EVALS_PER_SAMPLE = 10
_EVALS_FIXED = 2_000
#: the sweep's free runs only rank candidates: a looser tolerance is enough
_SWEEP_RTOL = 1e-6


class _Stop(ArithmeticError):
    """A free run must stop: budget, bound or deadline (integrate_zoh reports "diverged")."""


# ---------------------------------------------------------------------- derivatives


def _differentiator(
    kind: str, fd_order: int, n: int, drop_endpoints: bool
) -> ps.BaseDifferentiation | None:
    if kind == "fd":
        return ps.FiniteDifference(order=fd_order, drop_endpoints=drop_endpoints)
    window = min(11, n if n % 2 else n - 1)
    if window <= 3:
        return None
    return ps.SmoothedFiniteDifference(
        smoother_kws={"window_length": window, "polyorder": 3, "axis": 0},
        order=fd_order,
        drop_endpoints=drop_endpoints,
    )


def zoh_derivatives(
    t: NDArray,
    x: NDArray,
    u: NDArray,
    mask: NDArray,
    *,
    kind: str = "fd",
    fd_order: int = 6,
    drop_endpoints: bool = True,
) -> tuple[NDArray, NDArray, NDArray]:
    """Time derivatives at the training samples, one input segment at a time.

    Parameters
    ----------
    t, x, u : ndarray
        The record (time-first).
    mask : ndarray of bool (N,)
        Training samples; only these are read.
    kind : {"fd", "smoothed_fd"}
        pysindy ``FiniteDifference`` or ``SmoothedFiniteDifference``.
    fd_order : int
        Accuracy order of the stencils.
    drop_endpoints : bool
        Drop the samples at each segment's ends that only one-sided stencils reach
        (pysindy's ``drop_endpoints``): there the derivative has just jumped and the
        transient is fastest, and one-sided stencils are least accurate.

    Returns
    -------
    idx : ndarray of int
        Training samples that got a derivative (segments with fewer training samples than
        a stencil are skipped).
    x_used : ndarray (len(idx), n_x)
        States at those samples (smoothed for ``smoothed_fd``).
    x_dot : ndarray (len(idx), n_x)
    """
    n = t.size
    need = fd_order + 1
    idx_all, xs, xds = [], [], []
    for a, b in switch_segments(u):
        seg = np.arange(a, min(b + 1, n))  # the next segment's first sample ends this arc
        seg = seg[mask[seg]]
        if seg.size < need + (fd_order if drop_endpoints else 0) or not (seg < b).any():
            continue
        diff = _differentiator(kind, fd_order, seg.size, drop_endpoints)
        if diff is None:
            continue
        xd = np.asarray(diff(x[seg], t[seg]))
        xsm = np.asarray(getattr(diff, "smoothed_x_", x[seg]))
        keep = (seg < b) & np.all(np.isfinite(xd), axis=1)
        idx_all.append(seg[keep])
        xs.append(xsm[keep])
        xds.append(xd[keep])
    if not idx_all:
        return np.empty(0, int), np.empty((0, x.shape[1])), np.empty((0, x.shape[1]))
    return np.concatenate(idx_all), np.vstack(xs), np.vstack(xds)


def compress_rows(a_mat: NDArray, b_mat: NDArray) -> tuple[NDArray, NDArray]:
    """An equivalent regression with ``p + m`` rows instead of ``n`` (exact, not approximate).

    With ``[A B] = Q R`` (Householder QR, Q orthonormal), every residual ``A_S w - b_i``
    over any column subset ``S`` lies in ``range(Q)``, so ``||A_S w - b_i|| =
    ||R_A[:, S] w - R_B[:, i]||``: least squares, ridge and thresholding on ``(R_A, R_B)``
    give the same coefficients as on ``(A, B)``, in ``O((p + m)^3)`` per solve instead of
    ``O(n p^2)`` (STLSQ re-solves for every λ and iteration). The rows are divided by
    ``sqrt(n)`` first, so that ``alpha`` is a ridge weight relative to unit-RMS columns.
    """
    n, p = a_mat.shape
    ab = np.hstack([a_mat, b_mat]) / math.sqrt(n)
    if n <= ab.shape[1]:
        return ab[:, :p], ab[:, p:]
    r = np.linalg.qr(ab, mode="r")
    return r[:, :p], r[:, p:]


# ---------------------------------------------------------------------- the model RHS


class FeatureRHS:
    """``dx/dt = Ξ θ(x, u)`` on the active columns; picklable, vectorised.

    Parameters
    ----------
    monomials : Monomials
        The active columns over the base ``[x, u, k]``.
    coef : ndarray (n_x, n_active)
        Physical coefficients of those columns.
    plant : Plant or None
        For the key terms.
    key_terms : tuple
        Key terms in the base (empty for SINDYc).
    key_sizes : sequence of int
        Columns of each key term.
    fd_scale : ndarray (n_x,)
        Typical state magnitudes for the Jacobian's difference steps.

    Notes
    -----
    Only the key terms that an active column uses are evaluated; the single-point call
    (what the ODE solver makes) skips the 2-D bookkeeping. Inside
    :func:`integrate_zoh` floating-point warnings are already silenced.
    """

    def __init__(
        self,
        monomials: Monomials,
        coef: NDArray,
        plant: Plant | None,
        key_terms: Sequence[Any],
        key_sizes: Sequence[int],
        fd_scale: NDArray,
    ) -> None:
        self.coef = np.asarray(coef, dtype=float)
        self.plant = plant
        self.fd_scale = np.asarray(fd_scale, dtype=float)
        self.budget: int | None = None
        self.bound: NDArray | None = None
        self.deadline: float | None = None
        self.n_evals = 0
        n_xu = monomials.n_base - int(sum(key_sizes))
        used = {i for c in monomials.combos for i in c}
        # keep only the key terms some active column uses; renumber the base accordingly
        keep, remap, offset, pos = [], {}, n_xu, n_xu
        for kt, m in zip(key_terms, key_sizes, strict=True):
            cols = range(offset, offset + int(m))
            if used & set(cols):
                keep.append(kt)
                for c in cols:
                    remap[c] = pos
                    pos += 1
            offset += int(m)
        combos = [tuple(remap.get(i, i) for i in c) for c in monomials.combos]
        self.monomials = Monomials(combos, pos)
        self.key_terms = tuple(keep)

    def many(self, x: NDArray, u: NDArray) -> NDArray:
        """Derivatives at many points: ``x (N, n_x)``, ``u (N, n_u)`` -> ``(N, n_x)``."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        u = np.atleast_2d(np.asarray(u, dtype=float))
        if u.shape[0] != x.shape[0]:
            u = np.broadcast_to(u, (x.shape[0], u.shape[1]))
        with np.errstate(all="ignore"):
            parts = [x, u]
            if self.key_terms:
                parts.append(key_term_values(self.plant, x, u, self.key_terms))
            theta = self.monomials(np.hstack(parts))
            return theta @ self.coef.T

    def arm(self, budget: int, bound: NDArray | None, max_seconds: float | None) -> None:
        """Set the stop rules of one free run (evaluation budget, state bound, deadline)."""
        self.budget = int(budget)
        self.n_evals = 0
        self.bound = None if bound is None else np.asarray(bound, dtype=float)
        self.deadline = (
            None if max_seconds is None else time.perf_counter() + float(max_seconds)
        )

    def _count(self) -> None:
        self.n_evals += 1
        if self.budget is not None and self.n_evals > self.budget:
            raise _Stop(f"right-hand-side evaluation budget ({self.budget}) exhausted")
        if self.deadline is not None and time.perf_counter() > self.deadline:
            raise _Stop("wall-clock cap reached")

    def _check_state(self, x: NDArray) -> None:
        # checked here rather than by solver events: an event costs more than the RHS
        if self.bound is not None and not np.all(np.abs(x) <= self.bound):
            raise _Stop("state left the bound (100 training ranges) or is not finite")

    def __call__(self, t: float, x: NDArray, u: NDArray) -> NDArray:
        self._count()
        self._check_state(x)
        if self.key_terms:
            x2, u2 = x[None, :], u[None, :]
            ks = [np.ravel(kt.func(x2, u2, self.plant)) for kt in self.key_terms]
            base = np.concatenate([x, u, *ks])
        else:
            base = np.concatenate([x, u])
        return self.coef @ self.monomials.one(base)

    def jac(self, x: NDArray, u: NDArray) -> NDArray:
        """``df/dx`` by one batched forward difference (n_x + 1 points in one call)."""
        self._count()
        n = x.size
        h = 1.5e-8 * np.maximum(np.abs(x), self.fd_scale)
        pts = np.vstack([x, x[None, :] + np.diag(h)])
        f = self.many(pts, u[None, :])
        return ((f[1:] - f[0]) / h[:, None]).T.reshape(n, n)


# ---------------------------------------------------------------------- the estimator


class SINDyBase(Identifier):
    """Shared fit / sweep / free-run machinery of :class:`KSINDYc` and :class:`SINDYc`.

    Subclasses define ``__init__`` (their hyperparameters, stored unchanged) and
    :meth:`_make_library`. All hyperparameters named here must exist on the subclass:
    ``plant, threshold, n_coarse, n_fine, lambda_min, lambda_max, differentiation,
    fd_order, scaling, max_iter, alpha, parsimony, select_on, rtol, bound_factor,
    max_seconds``.

    Attributes
    ----------
    coef_ : ndarray (n_x, n_features)
        Identified coefficients in physical units (Eq. 12).
    coef_scaled_ : ndarray (n_x, n_features)
        The same in the scaled regression (what λ thresholds).
    lambda_ : float
        The chosen λ (scaled units when ``scaling=True``).
    sweep_ : list of dict
        ``stage, lambda, n_active, train_error, status`` per λ tried.
    feature_names_ : list of str
        Library columns, readable.
    library_ : pysindy BaseFeatureLibrary
        The fitted pysindy library.
    col_scale_, deriv_scale_ : ndarray
        Column and derivative RMS used for scaling (ones when ``scaling=False``).
    train_error_ : float
        Free-run training error of the chosen model.
    n_warmup_ : int
        1 (the free run takes the initial state from the record).
    """

    requires_states = True

    # -------------------------------------------------------------- hooks

    @abstractmethod
    def _make_library(
        self, x: NDArray, u: NDArray
    ) -> tuple[BaseFeatureLibrary, list[tuple[int, ...]], tuple[Any, ...], list[str]]:
        """``(fitted pysindy library, monomials over [x, u, k], key terms, base names)``."""

    # -------------------------------------------------------------- validation

    def _check_hyperparameters(self) -> None:
        if self.differentiation not in DIFFERENTIATIONS:
            raise IdentificationError(
                f"{self.name}: differentiation must be one of {DIFFERENTIATIONS}, "
                f"got {self.differentiation!r}"
            )
        if not isinstance(self.fd_order, int | np.integer) or self.fd_order < 1:
            raise IdentificationError(f"{self.name}: fd_order must be a positive int")
        if self.threshold is None:
            if not 0 < self.lambda_min < self.lambda_max:
                raise IdentificationError(
                    f"{self.name}: need 0 < lambda_min < lambda_max, got "
                    f"({self.lambda_min}, {self.lambda_max})"
                )
            if self.n_coarse < 2 or self.n_fine < 0:
                raise IdentificationError(f"{self.name}: need n_coarse >= 2, n_fine >= 0")
        elif not (math.isfinite(self.threshold) and self.threshold >= 0):
            raise IdentificationError(
                f"{self.name}: threshold must be a finite number >= 0, got {self.threshold}"
            )
        if self.select_on not in ("states", "output"):
            raise IdentificationError(
                f"{self.name}: select_on must be 'states' or 'output', got {self.select_on!r}"
            )
        if self.alpha < 0 or self.max_iter < 1:
            raise IdentificationError(f"{self.name}: need alpha >= 0 and max_iter >= 1")

    def _output_states(self, traj: Trajectory) -> tuple[int, ...]:
        """Which states are the outputs: the plant's, else found by equality in the data."""
        if self.plant is not None:
            out = tuple(self.plant.output_states)
            if len(out) != traj.n_outputs:
                raise IdentificationError(
                    f"{self.name}: the plant has {len(out)} outputs, the trajectory "
                    f"{traj.n_outputs}"
                )
            return out
        out = []
        for j in range(traj.n_outputs):
            hits = np.flatnonzero(np.all(traj.x == traj.y[:, [j]], axis=0))
            if hits.size == 0:
                raise IdentificationError(
                    f"{self.name}: output {j} is not one of the states; give plant= so "
                    "the output map is known"
                )
            out.append(int(hits[0]))
        return tuple(out)

    # -------------------------------------------------------------- fit

    def _fit(self, trajectory: Trajectory, mask: NDArray) -> None:
        # every matrix here is small (at most a few hundred columns): BLAS threads only
        # contend (a 75 x 66 SVD ran 15x slower with OpenBLAS threads on 2 busy cores)
        with threadpool_limits(limits=1, user_api="blas"):
            self._fit_impl(trajectory, mask)

    def _fit_impl(self, trajectory: Trajectory, mask: NDArray) -> None:
        self._check_hyperparameters()
        t, x, u = trajectory.t, trajectory.x, trajectory.u
        assert x is not None  # requires_states
        if self.plant is not None and (
            x.shape[1] != self.plant.n_states or u.shape[1] != self.plant.n_inputs
        ):
            raise IdentificationError(
                f"{self.name}: plant {self.plant.name} has {self.plant.n_states} states "
                f"and {self.plant.n_inputs} inputs; the trajectory has {x.shape[1]} and "
                f"{u.shape[1]}"
            )
        self.n_warmup_ = 1
        self.n_states_, self.n_inputs_ = x.shape[1], u.shape[1]
        self.output_states_ = self._output_states(trajectory)

        idx, x_d, x_dot = zoh_derivatives(
            t,
            x,
            u,
            mask,
            kind=self.differentiation,
            fd_order=int(self.fd_order),
            drop_endpoints=bool(self.drop_endpoints),
        )
        library, combos, key_terms, base_names = self._make_library(x[mask], u[mask])
        self.library_ = library
        self.key_terms_ = key_terms
        self.key_sizes_ = [
            kt(x[:1], u[:1], self.plant).shape[1] for kt in key_terms
        ]
        self.monomials_ = Monomials(combos, len(base_names))
        self.feature_names_ = self.monomials_.names(base_names)
        n_feat = self.monomials_.n_features
        self._check_enough(idx.size, n_feat)

        theta = self._theta(x_d, u[idx])
        bad = ~np.all(np.isfinite(theta), axis=0)
        if bad.any():
            names = [self.feature_names_[j] for j in np.flatnonzero(bad)]
            raise IdentificationError(
                f"{self.name}: library term(s) {names} are not finite on the training data"
            )

        # scaling (module docstring, step 3)
        if self.scaling:
            cs = np.sqrt(np.mean(theta**2, axis=0))
            ds = np.sqrt(np.mean(x_dot**2, axis=0))
            cs = np.where(cs > 0, cs, 1.0)
            ds = np.where(ds > 0, ds, 1.0)
        else:
            cs = np.ones(n_feat)
            ds = np.ones(self.n_states_)
        self.col_scale_, self.deriv_scale_ = cs, ds
        a_mat, b_mat = compress_rows(theta / cs, x_dot / ds)

        # the free-run data: from the first training sample, scored on training samples
        k0 = int(np.flatnonzero(mask)[0])
        x_tr = x[mask]
        rng_x = np.ptp(x_tr, axis=0)
        mag = np.max(np.abs(x_tr), axis=0)
        rng_x = np.maximum(rng_x, 1e-6 * np.maximum(mag, 1.0))
        self.bound_ = mag + self.bound_factor * rng_x
        self.x_scale_ = np.maximum(mag, rng_x)
        sd = np.std(x_tr, axis=0)
        self._sel = {
            "t": t[k0:],
            "u": u[k0:],
            "x0": x[k0],
            "mask": mask[k0:].copy(),
            "x": x[k0:],
            "sd": np.where(sd > 0, sd, rng_x),
        }
        self._sel["mask"][0] = False  # the initial state is given, not predicted

        fitted: dict[bytes, tuple[NDArray, float, str]] = {}
        sweep: list[dict[str, Any]] = []

        def try_lambda(lam: float, stage: str) -> None:
            coef_s = self._stlsq(a_mat, b_mat, lam)
            key = (coef_s != 0).tobytes()
            if key not in fitted:
                coef = coef_s * ds[:, None] / cs[None, :]
                err, status = self._train_error(coef)
                fitted[key] = (coef_s, err, status)
            coef_s, err, status = fitted[key]
            sweep.append(
                {
                    "stage": stage,
                    "lambda": float(lam),
                    "n_active": int(np.count_nonzero(coef_s)),
                    "train_error": float(err),
                    "status": status,
                }
            )

        if self.threshold is not None:
            try_lambda(float(self.threshold), "fixed")
        else:
            lo, hi = math.log10(self.lambda_min), math.log10(self.lambda_max)
            coarse = np.logspace(lo, hi, int(self.n_coarse))
            for lam in coarse:
                try_lambda(float(lam), "coarse")
            best = self._choose(sweep)
            step = (hi - lo) / (int(self.n_coarse) - 1)
            if self.n_fine > 0:
                offs = np.linspace(-step, step, int(self.n_fine) + 2)[1:-1]
                for o in offs:
                    lam = best["lambda"] * 10.0**o
                    if 0 < lam <= self.lambda_max and not np.isclose(o, 0.0):
                        try_lambda(float(lam), "fine")
        chosen = self._choose(sweep)
        self.sweep_ = sweep
        self.lambda_ = chosen["lambda"]
        coef_s = self._stlsq(a_mat, b_mat, self.lambda_)
        self.coef_scaled_ = coef_s
        self.coef_ = coef_s * ds[:, None] / cs[None, :]
        self.train_error_ = chosen["train_error"]
        self.train_status_ = chosen["status"]
        del self._sel

    def _theta(self, x: NDArray, u: NDArray) -> NDArray:
        parts = [x, u]
        if self.key_terms_:
            parts.append(key_term_values(self.plant, x, u, self.key_terms_))
        with np.errstate(all="ignore"):
            return self.monomials_(np.hstack(parts))

    def _stlsq(self, a_mat: NDArray, b_mat: NDArray, lam: float) -> NDArray:
        """Eq. 17 by pysindy's STLSQ on the scaled problem; returns scaled coefficients."""
        # the SVD solver: with alpha = 0 each ridge step is an exact pseudo-inverse
        # solve; sklearn's default (Cholesky on the normal equations) squares the
        # condition number (~1e7 for the CSTR library) and loses the true support
        opt = ps.STLSQ(
            threshold=lam,
            alpha=self.alpha,
            max_iter=int(self.max_iter),
            ridge_kw={"solver": "svd"},
            unbias=True,
        )
        with warnings.catch_warnings():
            # "eliminated all coefficients" and non-convergence are sweep outcomes here
            warnings.simplefilter("ignore")
            opt.fit(a_mat, b_mat)
        return np.asarray(opt.coef_, dtype=float).reshape(self.n_states_, -1)

    def _choose(self, sweep: list[dict[str, Any]]) -> dict[str, Any]:
        """Sparsest candidate within the parsimony slack of the best error (larger λ wins)."""
        best = min(r["train_error"] for r in sweep)
        if math.isfinite(best):
            slack = best * (1.0 + self.parsimony) + _PARSIMONY_ABS
            ok = [r for r in sweep if r["train_error"] <= slack]
        else:
            ok = list(sweep)
        return min(ok, key=lambda r: (r["n_active"], -r["lambda"]))

    def _train_error(self, coef: NDArray) -> tuple[float, str]:
        """Free-run error on the training samples (module docstring, step 5)."""
        sel = self._sel
        rtol = max(self.rtol, _SWEEP_RTOL)
        x_sim, status, _ = self._integrate(coef, sel["t"], sel["u"], sel["x0"], rtol)
        if status != "ok":
            return math.inf, "diverged"
        cols = (
            list(range(self.n_states_))
            if self.select_on == "states"
            else list(self.output_states_)
        )
        m = sel["mask"]
        if not m.any():
            return 0.0, "ok"
        e = x_sim[m][:, cols] - sel["x"][m][:, cols]
        rmse = np.sqrt(np.mean(e**2, axis=0))
        return float(np.mean(rmse / sel["sd"][cols])), "ok"

    # -------------------------------------------------------------- simulation

    def _rhs(self, coef: NDArray) -> FeatureRHS:
        active = np.flatnonzero(np.any(coef != 0, axis=0))
        return FeatureRHS(
            self.monomials_.subset(active),
            coef[:, active],
            self.plant,
            self.key_terms_,
            self.key_sizes_,
            self.x_scale_,
        )

    def _integrate(
        self, coef: NDArray, t: NDArray, u: NDArray, x0: NDArray, rtol: float | None = None
    ) -> tuple[NDArray, str, str]:
        rtol = self.rtol if rtol is None else rtol
        rhs = self._rhs(coef)
        rhs.arm(_EVALS_FIXED + _EVALS_PER_SAMPLE * t.size, self.bound_, self.max_seconds)
        x0 = np.asarray(x0, dtype=float)
        if not np.all(np.abs(x0) <= self.bound_):
            x = np.full((t.size, x0.size), np.nan)
            x[0] = x0
            return x, "diverged", "initial state outside the model's bound"
        x, status, msg = integrate_zoh(
            rhs,
            t,
            u,
            x0,
            jac=rhs.jac,
            method="LSODA",
            rtol=rtol,
            atol=1e-3 * rtol * self.x_scale_,
        )
        if status != "ok" or not np.all(np.isfinite(x)):
            return x, "diverged", msg or "non-finite state"
        return x, "ok", ""

    def _initial_state(self, trajectory: Trajectory) -> NDArray:
        if trajectory.x is not None:
            if trajectory.x.shape[1] != self.n_states_:
                raise IdentificationError(
                    f"{self.name}: the trajectory has {trajectory.x.shape[1]} states, the "
                    f"model {self.n_states_}"
                )
            return trajectory.x[0]
        if sorted(self.output_states_) == list(range(self.n_states_)):
            x0 = np.empty(self.n_states_)
            x0[list(self.output_states_)] = trajectory.y[0]
            return x0
        raise IdentificationError(
            f"{self.name}: the free run needs the full initial state; the trajectory has "
            "no states and the outputs do not cover them"
        )

    def _simulate(self, trajectory: Trajectory) -> Trajectory:
        if trajectory.u.shape[1] != self.n_inputs_:
            raise IdentificationError(
                f"{self.name}: the trajectory has {trajectory.u.shape[1]} inputs, the "
                f"model {self.n_inputs_}"
            )
        x0 = self._initial_state(trajectory)
        t0 = time.perf_counter()
        with threadpool_limits(limits=1, user_api="blas"):
            x, status, msg = self._integrate(self.coef_, trajectory.t, trajectory.u, x0)
        meta = {
            "status": status,
            "method": self.name,
            "sim_seconds": time.perf_counter() - t0,
        }
        out = list(self.output_states_)
        if status != "ok":
            # y all NaN so every score is infinite; x keeps the run up to the failure
            return Trajectory(
                t=trajectory.t,
                u=trajectory.u,
                y=np.full((trajectory.n_samples, len(out)), np.nan),
                x=x,
                allow_nonfinite=True,
                name="diverged",
                meta={**meta, "message": msg},
            )
        return Trajectory(
            t=trajectory.t, u=trajectory.u, y=x[:, out], x=x, name=self.name, meta=meta
        )

    def predict_derivative(self, x: NDArray, u: NDArray) -> NDArray:
        """One-step view: the model's ``dx/dt`` at given states and inputs (N, n_x)."""
        self._check_fitted()
        return self._rhs(self.coef_).many(np.atleast_2d(x), np.atleast_2d(u))

    # -------------------------------------------------------------- reporting

    def complexity(self) -> int:
        """Active terms (non-zero coefficients over all equations)."""
        self._check_fitted()
        return int(np.count_nonzero(self.coef_))

    def _state_names(self) -> list[str]:
        if self.plant is not None:
            return list(self.plant.state_names)
        return [f"x{i}" for i in range(self.n_states_)]

    def equations(self, precision: int = 6) -> list[str]:
        """``d<state>/dt = c1 term1 + c2 term2 ...`` in physical units, key terms by name."""
        self._check_fitted()
        out = []
        for name, row in zip(self._state_names(), self.coef_, strict=True):
            parts = []
            for c, term in zip(row, self.feature_names_, strict=True):
                if c == 0:
                    continue
                mag = f"{abs(c):.{precision}g}"
                body = mag if term == "1" else f"{mag} {term}"
                parts.append(("- " if c < 0 else "+ ") + body)
            rhs = " ".join(parts) if parts else "0"
            if rhs.startswith("+ "):
                rhs = rhs[2:]
            elif rhs.startswith("- "):
                rhs = "-" + rhs[2:]
            out.append(f"d{name}/dt = {rhs}")
        return out

    def summary(self) -> dict[str, Any]:
        """Equations (physical units), λ chosen, the λ sweep, sizes and settings."""
        self._check_fitted()
        return {
            "method": self.name,
            "plant": None if self.plant is None else self.plant.name,
            "time_unit": None if self.plant is None else self.plant.time_unit,
            "equations": self.equations(),
            "lambda": self.lambda_,
            "lambda_units": "scaled" if self.scaling else "physical",
            "n_active": self.complexity(),
            "n_library": len(self.feature_names_),
            "feature_names": list(self.feature_names_),
            "coefficients": self.coef_.tolist(),
            "train_error": self.train_error_,
            "train_status": self.train_status_,
            "sweep": [dict(r) for r in self.sweep_],
            "differentiation": f"{self.differentiation} (order {self.fd_order}), per "
            "input segment on training samples",
            "n_train": int(getattr(self, "n_train_", 0)),
        }

    def sweep_table(self) -> str:
        """The λ sweep as a plain-text table (stage, λ, active terms, error, status)."""
        self._check_fitted()
        lines = [f"{'stage':<7} {'lambda':>10} {'active':>6} {'train err':>11} status"]
        for r in self.sweep_:
            mark = " *" if r["lambda"] == self.lambda_ else ""
            lines.append(
                f"{r['stage']:<7} {r['lambda']:>10.4g} {r['n_active']:>6d} "
                f"{r['train_error']:>11.4g} {r['status']}{mark}"
            )
        return "\n".join(lines)

    # -------------------------------------------------------------- pysindy interop

    def to_pysindy(self, trajectory: Trajectory) -> ps.SINDy:
        """A ``pysindy.SINDy`` with the same library and coefficients (for comparison).

        The library is refitted on ``trajectory`` only to set pysindy's shapes; the
        coefficients are then overwritten with ``coef_`` (physical units).
        """
        from sklearn.base import clone

        self._check_fitted()
        model = ps.SINDy(
            optimizer=ps.STLSQ(threshold=0.0), feature_library=clone(self.library_)
        )
        names = [*self._state_names(), *self._input_names()]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            model.fit(trajectory.x, t=trajectory.t, u=trajectory.u, feature_names=names)
        model.optimizer.coef_ = self.coef_.copy()
        return model

    def _input_names(self) -> list[str]:
        if self.plant is not None:
            return list(self.plant.input_names)
        return [f"u{j}" for j in range(self.n_inputs_)]
