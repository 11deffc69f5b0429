"""The pipeline kSINDYc and SINDYc share (paper §3.1, Algorithm 1, Eqs. 11-17).

One fit is

1. **Derivatives from training samples only, per input segment.** Under zero-order hold
   the state is smooth between input switches and its derivative jumps at a switch, so a
   stencil across a switch is wrong by O(1). The record is cut into the intervals on which
   ``u`` is constant (:func:`nlsysid.simulate.switch_segments`); on each, pysindy's
   ``FiniteDifference(order=fd_order)`` (default 6, its non-uniform formula) runs on the
   *training* samples of the interval plus the first sample after it (``x`` is continuous
   there, so it closes the same smooth arc). Test samples are never read. The paper
   protocol's random 70 % makes the sub-grid non-uniform, which pysindy's non-uniform
   stencils handle. Why plain finite differences: the records are noise-free, where a
   6th-order stencil is accurate to ~1e-7 relative inside a segment and smoothing only
   biases. For noisy data ``differentiation="smoothed_fd"`` applies pysindy's
   ``SmoothedFiniteDifference`` (Savitzky-Golay, window up to 11) per segment and
   evaluates the library on the smoothed states, as pysindy does (Savitzky-Golay assumes a
   uniform grid: on the random sub-grid it is an approximation).
   **Segment ends.** The first and last samples of a segment only get one-sided stencils,
   right where the derivative has just jumped and the transient is fastest: their errors
   reach 1e-3 to 1e-1 of the RMS derivative. ``drop_endpoints=True`` drops them (pysindy's
   ``drop_endpoints`` per segment), ``False`` keeps them, and ``"auto"`` (default) fits
   both and lets the free-run error of step 5 choose: dropping recovers the true structure
   of the three-tank, CSTR and heat exchanger, but on the distillation column (tray time
   constants ≈ the 0.1 min sample time) the fast response is *only* in those samples.
2. **Library** Θ(x, u) on those samples (physical units), with checks that it is finite
   and that there are at least as many samples as columns.
3. **Scaling** (``scaling=True``; the variables span 1e-10 to 1e10). Every column of Θ is
   divided by its RMS over the derivative samples and every derivative by its RMS
   (equivalently: time made dimensionless per equation by ``τ_i = rms(x_i)/rms(dx_i/dt)``).
   It is a pure multiplication per column, so the sparsity pattern stays that of the
   physical terms (centring would split ``Ca exp(-E/RT)`` into two columns). A scaled
   coefficient is the RMS contribution of its term to its equation in units of that
   equation's RMS derivative, which makes one λ ∈ (0, 10] meaningful for every plant and
   equation. The rows are divided by ``sqrt(n)`` (``alpha`` is then a ridge weight
   relative to unit-RMS columns) and compressed exactly by a QR factorisation
   (:func:`compress_rows`). Coefficients are mapped back to physical units (``coef_``)
   for printing and simulation; ``coef_scaled_`` keeps what λ thresholded.
4. **STLSQ** (Eq. 17; pysindy ``STLSQ(threshold=λ, alpha, max_iter, unbias=True)``: ridge
   steps with hard thresholding until the support settles, then OLS on the support). The
   ridge steps use the SVD solver: the libraries are ill-conditioned (cond ≈ 2e7 for the
   CSTR, whose T varies by ±2 % around 440 K, so 1, T, T^2 are nearly collinear), and the
   default Cholesky solve of the normal equations squares that and loses the true support.
   ``alpha = 1e-12`` damps only numerically degenerate directions (singular values below
   ~1e-6 relative): the bioreactor's data lie on the invariant line
   ``X + Yxs S = Yxs Sin``, where ``Sin D - S D = X D / Yxs`` exactly; with ``alpha = 0``
   the pseudo-inverse spreads weight over such exactly dependent columns.
5. **λ sweep** (Algorithm 1): a coarse log-spaced grid of ``n_coarse`` values on
   ``[lambda_min, lambda_max]`` ⊂ (0, 10] (per derivative variant), then ``n_fine`` values
   log-spaced strictly between the neighbours of the best coarse candidate. Each distinct
   support (same support ⇒ same OLS coefficients, so it is simulated once) is scored by
   its **free-run simulation error on the training samples** (not derivative R²):
   simulated from the first training sample's state under the record's input, the RMSE
   over the training samples per state divided by the state's training std, averaged
   over the states (``select_on="states"``; ``"output"`` uses the measured outputs only).
   The choice is the sparsest candidate within ``parsimony`` (relative) plus 1e-3
   (absolute: 0.1 % of a std) of the smallest error, ties to the larger λ. The free runs
   of the sweep are integrated at ``max(rtol, 1e-6)`` in eight pieces; a candidate whose
   error so far already exceeds that slack is stopped (``"pruned"``: it cannot be
   chosen any more). ``threshold`` fixes λ and skips the sweep. The free runs cover at
   most ``select_samples`` samples from the first training sample (default 100 000, the
   training samples among them scored; None: the whole record): the regression uses
   every sample, but without the cap the selection cost grows as N times the number of
   distinct supports, and that number grows with N (9 to 15 free runs from 1e5 to 1e6
   samples of the bioreactor, a fit slope of 1.17: ``bench/bench_scaling.py`` before
   the cap, section "scaling" of ``bench/RESULTS.md``; with it:
   ``bench/bench_sindy_window.py``). Every
   record of the paper's grid is far shorter (at most 2 000 samples), so the cap changes
   none of its fits.
6. **Free run** with our own right-hand side ``dx/dt = Ξ θ(x, u)`` (:class:`FeatureRHS`:
   vectorised monomials of the active columns only; Jacobian by one batched forward
   difference), integrated by :func:`nlsysid.simulate.integrate_zoh` (exact zero-order
   hold, LSODA), not by pysindy's ``simulate`` (cubic input interpolation, silent
   truncation, ~100x slower: ``bench/bench_sindy.py``). It stops as ``"diverged"`` when a
   state leaves ``max|x_train| + bound_factor * range(x_train)`` (default 100 ranges) or
   is not finite, when the solver fails, after ``max_seconds`` of wall clock, or after a
   budget of right-hand-side evaluations (10 per sample plus 2000; healthy models use
   0.3-3), so a divergent model stops in bounded time and, the budget being
   deterministic, the same seed gives the same result. These checks run inside the
   right-hand side (a solver event costs more than the right-hand side itself).
"""

from __future__ import annotations

import hashlib
import itertools
import math
import time
import warnings
from abc import abstractmethod
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import pysindy as ps
from numpy.typing import NDArray

from nlsysid.blas_threads import one_blas_thread
from nlsysid.data import Trajectory
from nlsysid.identify.base import IdentificationError, Identifier, is_finite_real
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
#: right-hand-side calls over which a free run must gain 1e-3 sample times (else stalled)
_STALL_WINDOW = 200
#: the sweep's free runs only rank candidates: a looser tolerance is enough
_SWEEP_RTOL = 1e-6
#: SVDs of column subsets kept per fit (the same supports recur across targets and λ)
_SVD_CACHE_SIZE = 128
#: pieces of a sweep free run, after each of which a hopeless candidate is pruned
_N_CHUNKS = 8


class _Stop(ArithmeticError):
    """A free run must stop: budget, bound or deadline (integrate_zoh reports "diverged")."""


# ---------------------------------------------------------------------- derivatives


def _differentiator(kind: str, fd_order: int, n: int) -> ps.BaseDifferentiation | None:
    if kind == "fd":
        return ps.FiniteDifference(order=fd_order)
    window = min(11, n if n % 2 else n - 1)
    if window <= 3:
        return None
    return ps.SmoothedFiniteDifference(
        smoother_kws={"window_length": window, "polyorder": 3, "axis": 0},
        order=fd_order,
    )


def zoh_derivatives(
    t: NDArray,
    x: NDArray,
    u: NDArray,
    mask: NDArray,
    *,
    kind: str = "fd",
    fd_order: int = 6,
) -> tuple[NDArray, NDArray, NDArray, NDArray]:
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

    Returns
    -------
    idx : ndarray of int
        Training samples that got a derivative (segments with fewer training samples than
        a stencil are skipped).
    x_used : ndarray (len(idx), n_x)
        States at those samples (smoothed for ``smoothed_fd``).
    x_dot : ndarray (len(idx), n_x)
    edge : ndarray of bool (len(idx),)
        Rows only one-sided stencils reach (the rows pysindy's ``drop_endpoints=True``
        would drop, per segment): right after a switch the derivative has just jumped and
        the transient is fastest, and one-sided stencils are least accurate there.
    """
    n = t.size
    need = fd_order + 1
    n_stencil = 2 * ((1 + 1) // 2) - 1 + fd_order  # pysindy's stencil size for d = 1
    left = (n_stencil - 1) // 2
    right = left if fd_order % 2 == 0 else left + 1
    idx_all, xs, xds, edges = [], [], [], []
    for a, b in switch_segments(u):
        seg = np.arange(
            a, min(b + 1, n)
        )  # the next segment's first sample ends this arc
        seg = seg[mask[seg]]
        if seg.size < need or not (seg < b).any():
            continue
        diff = _differentiator(kind, fd_order, seg.size)
        if diff is None:
            continue
        xd = np.asarray(diff(x[seg], t[seg]))
        xsm = np.asarray(getattr(diff, "smoothed_x_", x[seg]))
        pos = np.arange(seg.size)
        edge = (pos < left) | (pos >= seg.size - right)
        keep = (seg < b) & np.all(np.isfinite(xd), axis=1)
        idx_all.append(seg[keep])
        xs.append(xsm[keep])
        xds.append(xd[keep])
        edges.append(edge[keep])
    if not idx_all:
        e = np.empty((0, x.shape[1]))
        return np.empty(0, int), e, e.copy(), np.empty(0, bool)
    return (
        np.concatenate(idx_all),
        np.vstack(xs),
        np.vstack(xds),
        np.concatenate(edges),
    )


class _STLSQ(ps.STLSQ):
    """pysindy's STLSQ, its ridge step solved by one numpy SVD.

    The algorithm is pysindy's (threshold, re-solve on the survivors, ``unbias``); only
    ``_regress`` is replaced by the arithmetic of scikit-learn's ``solver="svd"``
    (singular values below 1e-15 dropped) without its per-call input validation, which
    cost ~1 ms per ridge step against ~0.1 ms of linear algebra (a sweep makes thousands).
    With ``svd_cache`` (a dict) set, the SVD of a column subset is computed once per fit:
    every target's and every λ's first step is on the full library.
    """

    def _regress(
        self, x: NDArray, y: NDArray, dim: int, sparse_sub: NDArray
    ) -> NDArray:
        if self.sparse_ind is not None:  # pragma: no cover - not used here
            return super()._regress(x, y, dim, sparse_sub)
        x = np.ascontiguousarray(x)
        cache = getattr(self, "svd_cache", None)
        key = None
        if (
            cache is not None
        ):  # a 128-bit digest: collisions are not a practical concern
            key = (x.shape, hashlib.blake2b(x.tobytes(), digest_size=16).digest())
        if key is not None and key in cache:
            u_, s, vt = cache[key]
        else:
            u_, s, vt = np.linalg.svd(x, full_matrices=False)
            if key is not None:
                if len(cache) >= _SVD_CACHE_SIZE:
                    cache.clear()
                cache[key] = (u_, s, vt)
        d = np.zeros_like(s)
        nz = s > 1e-15
        d[nz] = s[nz] / (s[nz] ** 2 + self.alpha)
        self.iters += 1
        return vt.T @ (d * (u_.T @ np.asarray(y)))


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
        self.min_advance = 0.0
        self._window: tuple[int, float] = (0, -math.inf)
        n_xu = monomials.n_base - int(sum(key_sizes))
        used = {i for c in monomials.combos for i in c}
        # keep only the key terms some active column uses; renumber the base accordingly
        keep, remap, offset, pos = [], {}, n_xu, n_xu
        scalar = True  # every kept key term is one column (a point twin gives a float)
        for kt, m in zip(key_terms, key_sizes, strict=True):
            cols = range(offset, offset + int(m))
            if used & set(cols):
                keep.append(kt)
                scalar = scalar and int(m) == 1
                for c in cols:
                    remap[c] = pos
                    pos += 1
            offset += int(m)
        combos = [tuple(remap.get(i, i) for i in c) for c in monomials.combos]
        self.monomials = Monomials(combos, pos)
        self.key_terms = tuple(keep)
        # single-point twins of the key terms (all or none: the base's order is kept)
        points = [getattr(kt, "point", None) for kt in keep]
        use = keep and scalar and None not in points
        self._points = tuple(points) if use else None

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

    def arm(
        self,
        budget: int,
        bound: NDArray | None,
        max_seconds: float | None,
        min_advance: float = 0.0,
    ) -> None:
        """Set the stop rules of one free run: evaluation budget, state bound, deadline,
        and ``min_advance`` (time the solver must gain per ``_STALL_WINDOW`` calls)."""
        self.budget = int(budget)
        self.n_evals = 0
        self.min_advance = float(min_advance)
        self._window = (0, -math.inf)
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
        if self.bound is not None and not (np.abs(x) <= self.bound).all():
            raise _Stop("state left the bound (100 training ranges) or is not finite")

    def _check_progress(self, t: float) -> None:
        # a solver crawling (e.g. into a singular line of a key term) gains no time
        k0, t0 = self._window
        if self.n_evals - k0 >= _STALL_WINDOW:
            if t - t0 < self.min_advance:
                raise _Stop(f"solver stalled near t={t:g}")
            self._window = (self.n_evals, t)
        elif t0 == -math.inf:
            self._window = (self.n_evals, t)

    def __call__(self, t: float, x: NDArray, u: NDArray) -> NDArray:
        self._count()
        self._check_state(x)
        self._check_progress(t)
        if self._points is not None:
            base = np.concatenate([x, u, [f(x, u, self.plant) for f in self._points]])
        elif self.key_terms:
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
    fd_order, drop_endpoints, scaling, max_iter, alpha, parsimony, select_on,
    select_samples, rtol, bound_factor, max_seconds``.

    Attributes
    ----------
    coef_ : ndarray (n_x, n_features)
        Identified coefficients in physical units (Eq. 12).
    coef_scaled_ : ndarray (n_x, n_features)
        The same in the scaled regression (what λ thresholds).
    lambda_ : float
        The chosen λ (scaled units when ``scaling=True``).
    sweep_ : list of dict
        ``stage, lambda, segment_ends, n_active, train_error, status`` per λ tried
        (``status``: ``ok``, ``diverged``, or ``pruned`` with a lower bound as error).
    segment_ends_ : {"dropped", "kept"}
        The derivative variant of the chosen model (step 1).
    feature_names_ : list of str
        Library columns, readable.
    library_ : pysindy BaseFeatureLibrary
        The fitted pysindy library.
    col_scale_, deriv_scale_ : ndarray
        Column and derivative RMS used for scaling (ones when ``scaling=False``).
    train_error_ : float
        Free-run training error of the chosen model (over the selection window,
        ``select_samples``).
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
                raise IdentificationError(
                    f"{self.name}: need n_coarse >= 2, n_fine >= 0"
                )
        elif not (math.isfinite(self.threshold) and self.threshold >= 0):
            raise IdentificationError(
                f"{self.name}: threshold must be a finite number >= 0, got {self.threshold}"
            )
        if self.drop_endpoints not in (True, False, "auto"):
            raise IdentificationError(
                f"{self.name}: drop_endpoints must be True, False or 'auto', got "
                f"{self.drop_endpoints!r}"
            )
        if self.select_on not in ("states", "output"):
            raise IdentificationError(
                f"{self.name}: select_on must be 'states' or 'output', got {self.select_on!r}"
            )
        n_sel = self.select_samples
        if n_sel is not None and (
            isinstance(n_sel, bool)
            or not isinstance(n_sel, int | np.integer)
            or n_sel < 2
        ):
            raise IdentificationError(
                f"{self.name}: select_samples must be None or an int >= 2, got {n_sel!r}"
            )
        if not (is_finite_real(self.alpha) and self.alpha >= 0):
            raise IdentificationError(
                f"{self.name}: alpha must be a finite number >= 0, got {self.alpha!r}"
            )
        mi = self.max_iter
        if isinstance(mi, bool) or not isinstance(mi, int | np.integer) or mi < 1:
            raise IdentificationError(
                f"{self.name}: max_iter must be an integer >= 1, got {mi!r}"
            )
        # settings that would otherwise pass as a "diverged" model, a result
        for key, lo, strict in (
            ("parsimony", 0.0, False),
            ("rtol", 0.0, True),
            ("bound_factor", 0.0, True),
        ):
            v = getattr(self, key)
            if not (is_finite_real(v) and (v > lo if strict else v >= lo)):
                raise IdentificationError(
                    f"{self.name}: {key} must be a finite number "
                    f"{'>' if strict else '>='} {lo:g}, got {v!r}"
                )
        ms = self.max_seconds
        if ms is not None and not (is_finite_real(ms) and ms > 0):
            raise IdentificationError(
                f"{self.name}: max_seconds must be positive or None, got {ms!r}"
            )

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
        with one_blas_thread():
            self._fit_impl(trajectory, mask)

    def _fit_impl(self, trajectory: Trajectory, mask: NDArray) -> None:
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

        idx, x_d, x_dot, edge = zoh_derivatives(
            t, x, u, mask, kind=self.differentiation, fd_order=int(self.fd_order)
        )
        library, combos, key_terms, base_names = self._make_library(x[mask], u[mask])
        self.library_ = library
        self.key_terms_ = key_terms
        self.key_sizes_ = [kt(x[:1], u[:1], self.plant).shape[1] for kt in key_terms]
        self.monomials_ = Monomials(combos, len(base_names))
        self.feature_names_ = self.monomials_.names(base_names)
        n_feat = self.monomials_.n_features

        # one regression problem per treatment of the segment ends (step 1)
        choice = {True: ("dropped",), False: ("kept",), "auto": ("dropped", "kept")}
        problems: dict[str, dict[str, NDArray]] = {}
        for variant in choice[self.drop_endpoints]:
            rows = ~edge if variant == "dropped" else np.ones(idx.size, bool)
            auto = len(choice[self.drop_endpoints]) > 1
            if auto and variant == "dropped" and rows.sum() < n_feat:
                continue  # "auto" with too few interior rows: all rows only
            self._check_enough(int(rows.sum()), n_feat)
            problems[variant] = self._problem(x_d[rows], u[idx[rows]], x_dot[rows])

        self._prepare_free_runs(t, x, u, mask)
        self._svd_cache: dict[Any, Any] = {}
        fitted: dict[tuple[str, bytes], dict[str, Any]] = {}
        sweep: list[dict[str, Any]] = []

        def try_lambda(variant: str, lam: float, stage: str) -> None:
            prob = problems[variant]
            coef_s = self._stlsq(prob["a"], prob["b"], lam)
            key = (variant, (coef_s != 0).tobytes())
            if key not in fitted:
                coef = coef_s * prob["ds"][:, None] / prob["cs"][None, :]
                err, status = self._train_error(coef, self._slack(sweep))
                fitted[key] = {
                    "coef_s": coef_s,
                    "coef": coef,
                    "err": err,
                    "status": status,
                }
            got = fitted[key]
            sweep.append(
                {
                    "stage": stage,
                    "lambda": float(lam),
                    "segment_ends": variant,
                    "n_active": int(np.count_nonzero(got["coef_s"])),
                    "train_error": float(got["err"]),
                    "status": got["status"],
                    "_key": key,
                }
            )

        if self.threshold is not None:
            for variant in problems:
                try_lambda(variant, float(self.threshold), "fixed")
        else:
            lo, hi = math.log10(self.lambda_min), math.log10(self.lambda_max)
            for variant in problems:
                for lam in np.logspace(lo, hi, int(self.n_coarse)):
                    try_lambda(variant, float(lam), "coarse")
            # the fine sweep around the best coarse candidate (and its derivative variant)
            best = self._choose(sweep)
            step = (hi - lo) / (int(self.n_coarse) - 1)
            for o in np.linspace(-step, step, int(self.n_fine) + 2)[1:-1]:
                lam = best["lambda"] * 10.0**o
                if 0 < lam <= self.lambda_max and not np.isclose(o, 0.0):
                    try_lambda(best["segment_ends"], float(lam), "fine")
        chosen = self._choose(sweep)
        got = fitted[chosen["_key"]]
        prob = problems[chosen["segment_ends"]]
        self.sweep_ = [{k: v for k, v in r.items() if k != "_key"} for r in sweep]
        self.lambda_ = chosen["lambda"]
        self.segment_ends_ = chosen["segment_ends"]
        self.coef_scaled_ = got["coef_s"]
        self.coef_ = got["coef"]
        self.col_scale_, self.deriv_scale_ = prob["cs"], prob["ds"]
        self.train_error_ = chosen["train_error"]
        self.train_status_ = chosen["status"]
        del self._sel, self._svd_cache

    def _problem(
        self, x_d: NDArray, u_d: NDArray, x_dot: NDArray
    ) -> dict[str, NDArray]:
        """Θ on the derivative samples, checked, scaled (step 3) and row-compressed."""
        theta = self._theta(x_d, u_d)
        bad = ~np.all(np.isfinite(theta), axis=0)
        if bad.any():
            names = [self.feature_names_[j] for j in np.flatnonzero(bad)]
            raise IdentificationError(
                f"{self.name}: library term(s) {names} are not finite on the training data"
            )
        if self.scaling:
            cs = np.sqrt(np.mean(theta**2, axis=0))
            ds = np.sqrt(np.mean(x_dot**2, axis=0))
            cs = np.where(cs > 0, cs, 1.0)
            ds = np.where(ds > 0, ds, 1.0)
        else:
            cs = np.ones(theta.shape[1])
            ds = np.ones(x_dot.shape[1])
        a_mat, b_mat = compress_rows(theta / cs, x_dot / ds)
        return {"a": a_mat, "b": b_mat, "cs": cs, "ds": ds}

    def _prepare_free_runs(
        self, t: NDArray, x: NDArray, u: NDArray, mask: NDArray
    ) -> None:
        """Bounds, scales and the training free run's data (step 5)."""
        k0 = int(np.flatnonzero(mask)[0])  # from the first training sample
        # the selection window: at most select_samples grid points (module docstring)
        k1 = t.size if self.select_samples is None else k0 + int(self.select_samples)
        x_tr = x[mask]
        rng_x = np.ptp(x_tr, axis=0)
        mag = np.max(np.abs(x_tr), axis=0)
        rng_x = np.maximum(rng_x, 1e-6 * np.maximum(mag, 1.0))
        self.bound_ = mag + self.bound_factor * rng_x
        self.x_scale_ = np.maximum(mag, rng_x)
        sd = np.std(x_tr, axis=0)
        cols = (
            list(range(self.n_states_))
            if self.select_on == "states"
            else list(self.output_states_)
        )
        m = mask[k0:k1].copy()
        m[0] = False  # the initial state is given, not predicted
        self._sel = {
            "t": t[k0:k1],
            "u": u[k0:k1],
            "x0": x[k0],
            "mask": m,
            "x": x[k0:k1],
            "sd": np.where(sd > 0, sd, rng_x)[cols],
            "cols": cols,
        }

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
        opt = _STLSQ(
            threshold=lam,
            alpha=self.alpha,
            max_iter=int(self.max_iter),
            ridge_kw={"solver": "svd"},
            unbias=True,
        )
        opt.svd_cache = self._svd_cache
        with warnings.catch_warnings():
            # "eliminated all coefficients" and non-convergence are sweep outcomes here
            warnings.simplefilter("ignore")
            opt.fit(a_mat, b_mat)
        return np.asarray(opt.coef_, dtype=float).reshape(self.n_states_, -1)

    def _slack(self, sweep: list[dict[str, Any]]) -> float:
        """The error below which a candidate can still be chosen (it only shrinks)."""
        errs = [r["train_error"] for r in sweep if r["status"] == "ok"]
        if not errs:
            return math.inf
        return min(errs) * (1.0 + self.parsimony) + _PARSIMONY_ABS

    def _choose(self, sweep: list[dict[str, Any]]) -> dict[str, Any]:
        """Sparsest candidate within the parsimony slack of the best error (larger λ wins)."""
        slack = self._slack(sweep)
        ok = [r for r in sweep if r["status"] == "ok" and r["train_error"] <= slack]
        if not ok:  # every candidate diverged: the sparsest, as a result
            ok = list(sweep)
        return min(ok, key=lambda r: (r["n_active"], -r["lambda"]))

    def _train_error(self, coef: NDArray, slack: float = math.inf) -> tuple[float, str]:
        """Free-run error on the training samples (module docstring, step 5).

        Integrated in chunks; once the error accumulated so far already exceeds ``slack``
        (a lower bound on the final error, since squared errors only add up) the run stops
        as ``"pruned"``: such a candidate can no longer be chosen.
        """
        sel = self._sel
        cols, m, sd = sel["cols"], sel["mask"], sel["sd"]
        n_scored = int(m.sum())
        if n_scored == 0:
            return 0.0, "ok"
        state: dict[str, Any] = {"sse": np.zeros(len(cols)), "pruned": False}

        def on_chunk(a: int, b: int, xs: NDArray) -> bool:
            mm = m[a + 1 : b + 1]
            e = xs[1:][mm][:, cols] - sel["x"][a + 1 : b + 1][mm][:, cols]
            state["sse"] += np.sum(e**2, axis=0)
            bound = float(np.mean(np.sqrt(state["sse"] / n_scored) / sd))
            if bound > slack:
                state["pruned"] = True
                return False
            return True

        rtol = max(self.rtol, _SWEEP_RTOL)
        _, status, _ = self._integrate(
            coef, sel["t"], sel["u"], sel["x0"], rtol, on_chunk=on_chunk
        )
        err = float(np.mean(np.sqrt(state["sse"] / n_scored) / sd))
        if state["pruned"]:
            return err, "pruned"
        if status != "ok":
            return math.inf, "diverged"
        return err, "ok"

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
        self,
        coef: NDArray,
        t: NDArray,
        u: NDArray,
        x0: NDArray,
        rtol: float | None = None,
        on_chunk: Any = None,
    ) -> tuple[NDArray, str, str]:
        """Free run under zero-order hold; ``on_chunk(a, b, x[a:b+1])`` may stop it early.

        With ``on_chunk`` the grid is integrated in ``_N_CHUNKS`` pieces (exact: each
        piece restarts from the previous one's last state under the same held inputs).
        """
        rtol = self.rtol if rtol is None else rtol
        rhs = self._rhs(coef)
        dt_min = float(np.min(np.diff(t))) if t.size > 1 else 0.0
        rhs.arm(
            _EVALS_FIXED + _EVALS_PER_SAMPLE * t.size,
            self.bound_,
            self.max_seconds,
            min_advance=1e-3 * dt_min,
        )
        x0 = np.asarray(x0, dtype=float)
        x = np.full((t.size, x0.size), np.nan)
        x[0] = x0
        if not np.all(np.abs(x0) <= self.bound_):
            return x, "diverged", "initial state outside the model's bound"
        n_chunks = 1 if on_chunk is None else _N_CHUNKS
        cuts = np.unique(np.linspace(0, t.size - 1, n_chunks + 1).round().astype(int))
        for a, b in itertools.pairwise(cuts):
            xs, status, msg = integrate_zoh(
                rhs,
                t[a : b + 1],
                u[a : b + 1],
                x[a],
                jac=rhs.jac,
                method="LSODA",
                rtol=rtol,
                atol=1e-3 * rtol * self.x_scale_,
            )
            x[a : b + 1] = xs
            if status != "ok" or not np.all(np.isfinite(xs)):
                return x, "diverged", msg or "non-finite state"
            if on_chunk is not None and not on_chunk(int(a), int(b), xs):
                return x, "pruned", "stopped: cannot beat the best candidate"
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
        with one_blas_thread():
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
            "sweep_table": self.sweep_table(),
            "differentiation": f"{self.differentiation} (order {self.fd_order}), per "
            "input segment on training samples",
            "segment_ends": self.segment_ends_,
            "n_train": int(getattr(self, "n_train_", 0)),
        }

    def sweep_table(self) -> str:
        """The λ sweep as plain text (stage, ends, λ, active terms, error, status; * chosen)."""
        self._check_fitted()
        lines = [
            f"{'stage':<6} {'ends':<7} {'lambda':>10} {'active':>6} {'train err':>10} status"
        ]
        for r in self.sweep_:
            mark = (
                " *"
                if r["lambda"] == self.lambda_
                and r["segment_ends"] == self.segment_ends_
                else ""
            )
            lines.append(
                f"{r['stage']:<6} {r['segment_ends']:<7} {r['lambda']:>10.4g} "
                f"{r['n_active']:>6d} {r['train_error']:>10.4g} {r['status']}{mark}"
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
