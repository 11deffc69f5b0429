"""The estimator kSINDYc and SINDYc share: fit, λ sweep, free run, reporting.

The steps of a fit are documented in :mod:`nlsysid.identify.sindy`; each lives in its own
module, and :class:`SINDyBase` strings them together.
"""

from __future__ import annotations

import time
import warnings
from abc import abstractmethod
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import pysindy as ps
from numpy.typing import NDArray

from nlsysid.blas_threads import one_blas_thread
from nlsysid.data import Trajectory
from nlsysid.identify.base import IdentificationError, Identifier
from nlsysid.identify.constraints import (
    RANDOM_STATE,
    Boolean,
    InstanceOf,
    Interval,
    Options,
)
from nlsysid.identify.libraries import (
    CollinearColumnsWarning,
    Monomials,
    dependent_columns,
    key_term_values,
)
from nlsysid.identify.sindy.derivatives import DIFFERENTIATIONS, zoh_derivatives
from nlsysid.identify.sindy.ensemble import ensemble_stage, inclusion_table, to_metrics
from nlsysid.identify.sindy.noise_level import CLEAN_SNR_DB, noise_sd, snr_db
from nlsysid.identify.sindy.refine import refine_candidates
from nlsysid.identify.sindy.regression import scaled_problem
from nlsysid.identify.sindy.rhs import FeatureRHS, OnChunk, free_run
from nlsysid.identify.sindy.selection import (
    SelectionWindow,
    free_run_error,
    sweep_lambda,
)
from nlsysid.identify.sindy.smoothing import choose_window, smooth_segments
from nlsysid.identify.sindy.weak import MIN_NODES, weak_rows
from nlsysid.plants.base import Plant
from nlsysid.simulate import switch_segments

if TYPE_CHECKING:
    from pysindy.feature_library.base import BaseFeatureLibrary

_POSITIVE = Interval("real", 0, None, closed="neither")


#: ridge weights of ``alpha="auto"`` relative to unit-RMS columns: on a clean record it
#: damps only numerically degenerate directions; on a noisy one it is pysindy's STLSQ
#: default
CLEAN_ALPHA = 1e-12
NOISY_ALPHA = 0.05


class EmptyModelWarning(UserWarning):
    """The chosen model has no active term: every equation is ``dx/dt = 0``."""


class UndefinedTermsWarning(UserWarning):
    """Library terms are not defined (not finite) on some noisy training samples: they
    were evaluated on the smoothed states there, and rows still undefined were dropped."""


_NON_NEGATIVE = Interval("real", 0, None)


class SINDyBase(Identifier):
    """Shared fit / sweep / free-run machinery of :class:`KSINDYc` and :class:`SINDYc`.

    Subclasses define ``__init__`` (their hyperparameters, stored unchanged) and
    :meth:`_make_library`, and extend ``_parameter_constraints``. All hyperparameters
    declared here must exist on the subclass.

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
    _parameter_constraints: ClassVar[dict[str, Any]] = {
        "plant": [None, InstanceOf((Plant,), "a Plant")],
        "threshold": [None, _NON_NEGATIVE],
        "n_coarse": [Interval("int", 2, None, whole_floats=True)],
        "n_fine": [Interval("int", 0, None, whole_floats=True)],
        "lambda_min": [_POSITIVE],
        "lambda_max": [_POSITIVE],
        "differentiation": [Options(*DIFFERENTIATIONS)],
        "fd_order": [Interval("int", 1, None)],
        "weak_width": [None, Interval("int", MIN_NODES, None)],
        "refine": [Boolean(), Options("auto")],
        "n_refine": [Interval("int", 1, None)],
        "refine_pool": [Options("best", "sparsity")],
        "n_prune": [Interval("int", 0, None)],
        "stability_starts": [Interval("int", 0, None)],
        "refine_nfev": [Interval("int", 1, None)],
        "n_ensemble": [Interval("int", 0, None)],
        "support": [Options("sweep", "ensemble")],
        "random_state": RANDOM_STATE,
        "drop_endpoints": [Boolean(), Options("auto")],
        "scaling": [Boolean()],
        "max_iter": [Interval("int", 1, None)],
        "alpha": [_NON_NEGATIVE, Options("auto")],
        "parsimony": [_NON_NEGATIVE],
        "select_on": [Options("states", "output")],
        "select_samples": [None, Interval("int", 2, None)],
        # settings that would otherwise pass as a "diverged" model, a result
        "rtol": [_POSITIVE],
        "bound_factor": [_POSITIVE],
        "max_seconds": [None, _POSITIVE],
    }

    # -------------------------------------------------------------- hooks

    @abstractmethod
    def _make_library(
        self, x: NDArray, u: NDArray
    ) -> tuple[BaseFeatureLibrary, list[tuple[int, ...]], tuple[Any, ...], list[str]]:
        """``(fitted pysindy library, monomials over [x, u, k], key terms, base names)``."""

    # -------------------------------------------------------------- validation

    def _check_hyperparameters(self) -> None:
        if self.support == "ensemble" and int(self.n_ensemble) < 1:
            raise IdentificationError(
                f"{self.name}: support='ensemble' needs n_ensemble >= 1 (bags), got "
                f"{self.n_ensemble!r}"
            )
        if self.threshold is None and not self.lambda_min < self.lambda_max:
            raise IdentificationError(
                f"{self.name}: need 0 < lambda_min < lambda_max, got "
                f"({self.lambda_min}, {self.lambda_max})"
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
        # contend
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

        self.smoothing_window_: int | None = None
        self._smooth_cache: NDArray | None = None
        self.noise_sd_ = noise_sd(x, u, mask)
        self.snr_db_ = snr_db(x, u, mask, sigma=self.noise_sd_)
        self.noisy_ = bool(np.any(self.snr_db_ < CLEAN_SNR_DB))
        self.differentiation_ = self._resolve_differentiation()
        self.alpha_ = self._resolve_alpha()
        library, combos, key_terms, base_names = self._make_library(x[mask], u[mask])
        self.library_ = library
        self.key_terms_ = key_terms
        self.key_sizes_ = [kt(x[:1], u[:1], self.plant).shape[1] for kt in key_terms]
        self.monomials_ = Monomials(combos, len(base_names))
        self.feature_names_ = self.monomials_.names(base_names)
        n_feat = self.monomials_.n_features
        if self.differentiation_ == "weak":
            problems = {"weak": self._weak_problem(t, x, u, mask, n_feat)}
        else:
            problems = self._derivative_problems(t, x, u, mask, n_feat)
        self._warn_if_collinear(problems)

        window = self._prepare_free_runs(t, x, u, mask)

        def score(coef: NDArray, limit: float) -> tuple[float, str]:
            return free_run_error(self._integrate, window, coef, self.rtol, limit)

        distinct: list[dict[str, Any]] = []
        sweep, chosen, got = sweep_lambda(problems, score, self, distinct)
        prob = problems[chosen["segment_ends"]]
        self.ensemble_ = None
        if int(self.n_ensemble) > 0:
            chosen, got = ensemble_stage(self, problems, chosen, got, distinct, score)
        self.refined_: list[dict[str, Any]] = []
        if self.refine is True or (self.refine == "auto" and self.noisy_):
            chosen, got = refine_candidates(self, distinct, chosen, window, problems)
        self.sweep_ = sweep
        self.lambda_ = chosen["lambda"]
        self.segment_ends_ = chosen["segment_ends"]
        self.coef_scaled_ = got["coef_s"]
        self.coef_ = got["coef"]
        self.col_scale_, self.deriv_scale_ = prob["cs"], prob["ds"]
        self.train_error_ = chosen["train_error"]
        self.train_status_ = chosen["status"]
        self._smooth_cache = None  # only the fit reads it
        self.empty_model_ = not np.any(self.coef_ != 0)
        if self.empty_model_:
            warnings.warn(
                f"{self.name}: the chosen model is empty (every dx/dt = 0): no candidate "
                "of the λ sweep simulated better; lower lambda_min, check the library, "
                "or check that the states move in the training record",
                EmptyModelWarning,
                stacklevel=4,
            )

    def _resolve_alpha(self) -> float:
        """``"auto"``: the ridge weight :data:`NOISY_ALPHA` on a noisy record (errors in
        the library's variables spread least squares over near-collinear columns, which no
        threshold then removes), :data:`CLEAN_ALPHA` on a clean one."""
        if self.alpha != "auto":
            return float(self.alpha)
        return NOISY_ALPHA if self.noisy_ else CLEAN_ALPHA

    def _resolve_differentiation(self) -> str:
        """``"auto"``: smoothed finite differences (the window from the data) on a noisy
        record, plain ones on a clean one (:mod:`~nlsysid.identify.sindy.noise_level`);
        ``bench/RESULTS.md`` has the comparison with the weak form that chose it."""
        if self.differentiation != "auto":
            return str(self.differentiation)
        return "smoothed_fd" if self.noisy_ else "fd"

    def _derivative_problems(
        self, t: NDArray, x: NDArray, u: NDArray, mask: NDArray, n_feat: int
    ) -> dict[str, dict[str, NDArray]]:
        """One problem per treatment of the segment ends (step 1)."""
        smoothing = self.differentiation_ == "smoothed_fd"
        idx, x_d, x_dot, edge = zoh_derivatives(
            t,
            x,
            u,
            mask,
            kind=self.differentiation_,
            fd_order=int(self.fd_order),
            window=self._smoothing_window(x, u, mask) if smoothing else 11,
        )

        choice = {True: ("dropped",), False: ("kept",), "auto": ("dropped", "kept")}
        starts = np.array([a for a, _ in switch_segments(u)])
        problems: dict[str, dict[str, NDArray]] = {}
        for variant in choice[self.drop_endpoints]:
            rows = ~edge if variant == "dropped" else np.ones(idx.size, bool)
            auto = len(choice[self.drop_endpoints]) > 1
            if auto and variant == "dropped" and rows.sum() < n_feat:
                continue  # "auto" with too few interior rows: all rows only
            self._check_enough(int(rows.sum()), n_feat)
            sel = idx[rows]
            prob = self._problem(
                x_d[rows],
                u[sel],
                x_dot[rows],
                lambda sel=sel: self._smoothed(x, u, mask)[sel],
            )
            th, xd, kept = prob["rows"]
            groups = np.searchsorted(starts, sel[kept], side="right") - 1
            problems[variant] = {**prob, "rows": (th, xd, groups)}
        return problems

    def _weak_problem(
        self, t: NDArray, x: NDArray, u: NDArray, mask: NDArray, n_feat: int
    ) -> dict[str, NDArray]:
        """The weak-form problem (:mod:`~nlsysid.identify.sindy.weak`)."""
        n_train = int(np.count_nonzero(mask))
        # pysindy's weak form: windows a tenth of the record wide
        width = self.weak_width if self.weak_width is not None else n_train // 10
        rows = weak_rows(t, u, mask, int(width), max(100, 2 * n_feat))
        self.weak_width_ = rows.width
        self._check_enough(rows.n_rows, n_feat)
        # the library on the measured states (pysindy's weak form does the same); the
        # smoothed states only where a term is undefined on them
        theta, bad = self._defined_theta(
            x[rows.nodes],
            lambda: self._smoothed(x, u, mask)[rows.nodes],
            u[rows.u_index],
        )
        keep = np.ones(rows.n_rows, bool)
        if bad.any():
            # a row whose window touches an undefined node is dropped
            theta[bad] = 0.0
            keep = np.asarray(abs(rows.value) @ bad.astype(float)).ravel() == 0
            self._check_enough(int(keep.sum()), n_feat)
        a_mat = np.asarray(rows.value[keep] @ theta)
        b_mat = np.asarray(rows.slope[keep] @ x[rows.x_nodes])
        out = scaled_problem(a_mat, b_mat, self.scaling)
        return {**out, "rows": (a_mat, b_mat, rows.groups[keep])}

    def _smoothing_window(self, x: NDArray, u: NDArray, mask: NDArray) -> int:
        """The Savitzky-Golay window of this fit, chosen from the data (once)."""
        if getattr(self, "smoothing_window_", None) is None:
            self.smoothing_window_ = choose_window(x, u, mask, self.noise_sd_)
        return int(self.smoothing_window_)

    def _smoothed(self, x: NDArray, u: NDArray, mask: NDArray) -> NDArray:
        """The training states smoothed per input segment (computed once per fit)."""
        if self._smooth_cache is None:
            w = self._smoothing_window(x, u, mask)
            self._smooth_cache = smooth_segments(x, u, mask, w)
        return self._smooth_cache

    def _defined_theta(
        self, x_lib: NDArray, smoothed: Callable[[], NDArray], u_lib: NDArray
    ) -> tuple[NDArray, NDArray]:
        """Θ on ``x_lib``; where a term is undefined, on the smoothed states instead.

        Returns Θ and the rows still undefined (to be dropped). A term undefined on every
        row is an error naming it; otherwise :class:`UndefinedTermsWarning` names the
        terms and how many samples were affected.
        """
        theta = self._theta(x_lib, u_lib)
        bad = ~np.all(np.isfinite(theta), axis=1)
        if not bad.any():
            return theta, bad
        cols = np.flatnonzero(~np.all(np.isfinite(theta), axis=0))
        theta[bad] = self._theta(smoothed()[bad], u_lib[bad])
        still = ~np.all(np.isfinite(theta), axis=1)
        names = [self.feature_names_[j] for j in cols]
        if still.all():
            self._check_finite(theta)
        warnings.warn(
            f"{self.name}: library term(s) {names} are not defined on {int(bad.sum())} "
            f"of {bad.size} training samples (noisy states cross a singular line); "
            f"evaluated on the smoothed states there, {int(still.sum())} still "
            "undefined and dropped",
            UndefinedTermsWarning,
            stacklevel=6,
        )
        return theta, still

    def _check_finite(self, theta: NDArray) -> None:
        bad = ~np.all(np.isfinite(theta), axis=0)
        if bad.any():
            names = [self.feature_names_[j] for j in np.flatnonzero(bad)]
            raise IdentificationError(
                f"{self.name}: library term(s) {names} are not finite on the training data"
            )

    def _problem(
        self,
        x_d: NDArray,
        u_d: NDArray,
        x_dot: NDArray,
        smoothed: Callable[[], NDArray] | None = None,
    ) -> dict[str, NDArray]:
        """Θ on the derivative samples, checked, scaled and row-compressed (steps 2-3).

        ``smoothed()`` gives the smoothed states of the same rows, read only where a
        term is undefined (:meth:`_defined_theta`)."""
        theta = self._theta(x_d, u_d)
        keep = np.ones(theta.shape[0], bool)
        if smoothed is not None and not np.all(np.isfinite(theta)):
            theta, still = self._defined_theta(x_d, smoothed, u_d)
            keep = ~still
            theta, x_dot = theta[keep], x_dot[keep]
            self._check_enough(theta.shape[0], theta.shape[1])
        self._check_finite(theta)
        out = scaled_problem(theta, x_dot, self.scaling)
        return {**out, "rows": (theta, x_dot, np.flatnonzero(keep))}

    def _warn_if_collinear(self, problems: dict[str, dict[str, NDArray]]) -> None:
        """Warn (:class:`CollinearColumnsWarning`) when library columns are exactly
        linearly dependent on the training samples: STLSQ then splits a true term among
        them (binary PRBS: ``u^2 = (a + b) u - a b``). Only reads the problems."""
        cols = sorted({j for p in problems.values() for j in dependent_columns(p["a"])})
        if not cols:
            return
        names = [self.feature_names_[j] for j in cols]
        warnings.warn(
            f"{self.name}: library columns {names} are linearly dependent on the training "
            "data, so their coefficients are not identifiable (the fit may split a true "
            "term among them; e.g. a binary input makes u^2 a combination of u and 1); "
            "excite with more input levels (a multilevel or random-amplitude signal) "
            "or drop one of them from the library",
            CollinearColumnsWarning,
            stacklevel=5,
        )

    def _prepare_free_runs(
        self, t: NDArray, x: NDArray, u: NDArray, mask: NDArray
    ) -> SelectionWindow:
        """The free runs' bound and scales, and the window that scores candidates."""
        x_tr = x[mask]
        rng_x = np.ptp(x_tr, axis=0)
        mag = np.max(np.abs(x_tr), axis=0)
        rng_x = np.maximum(rng_x, 1e-6 * np.maximum(mag, 1.0))
        self.bound_ = mag + self.bound_factor * rng_x
        self.x_scale_ = np.maximum(mag, rng_x)
        cols = (
            list(range(self.n_states_))
            if self.select_on == "states"
            else list(self.output_states_)
        )
        return SelectionWindow.build(t, x, u, mask, self.select_samples, cols, rng_x)

    def _theta(self, x: NDArray, u: NDArray) -> NDArray:
        parts = [x, u]
        if self.key_terms_:
            parts.append(key_term_values(self.plant, x, u, self.key_terms_))
        with np.errstate(all="ignore"):
            return self.monomials_(np.hstack(parts))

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
        on_chunk: OnChunk | None = None,
    ) -> tuple[NDArray, str, str]:
        """Free run of ``coef`` (:func:`~nlsysid.identify.sindy.rhs.free_run`)."""
        return free_run(
            self._rhs(coef),
            t,
            u,
            x0,
            bound=self.bound_,
            x_scale=self.x_scale_,
            rtol=self.rtol if rtol is None else rtol,
            max_seconds=self.max_seconds,
            on_chunk=on_chunk,
        )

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
            "differentiation_used": self.differentiation_,
            "noise_snr_db_estimate": [float(v) for v in self.snr_db_],
            "smoothing_window": getattr(self, "smoothing_window_", None),
            "weak_width": getattr(self, "weak_width_", None),
            "refined": [dict(r) for r in self.refined_],
            "empty_model": bool(self.empty_model_),
            "ensemble": None
            if self.ensemble_ is None
            else inclusion_table(
                self.ensemble_, list(self.feature_names_), self._equation_names()
            ),
            "n_train": int(getattr(self, "n_train_", 0)),
        }

    def _equation_names(self) -> list[str]:
        return [f"d{n}/dt" for n in self._state_names()]

    def extra_metrics(self) -> dict[str, float]:
        """Metrics beyond the scores, for tracking: the ensemble's inclusion
        probabilities and intervals (when ``n_ensemble > 0``) and whether the model is
        empty."""
        self._check_fitted()
        out = {"model/empty": float(self.empty_model_)}
        if self.ensemble_ is not None:
            out.update(
                to_metrics(
                    self.ensemble_, list(self.feature_names_), self._equation_names()
                )
            )
        return out

    def run_tags(self) -> dict[str, str]:
        """Tags for tracking: an empty model is tagged, so it can be found."""
        self._check_fitted()
        return {"empty_model": "true"} if self.empty_model_ else {}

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
