"""ARX: the linear baseline on the regressors of N3ARX (paper §3.3, Eq. 27 with F linear).

.. math::

    y(t) = c + \\sum_{i=1}^{n_a} A_i\\, y(t-i) + \\sum_{j=0}^{n_b-1} B_j\\, u(t-n_k-j)

fitted by linear least squares on one-step pairs (series-parallel) and evaluated by free-run
simulation (parallel), with the conventions of :mod:`nlsysid.identify.narx_data`:
standardised channels, ``n_k = 1`` by default, training pairs only where the target and
its lagged outputs are training samples, warm-up ``n_warmup_ = max lag``.

With several outputs the orders may differ per input-output pair, as MATLAB's ``arx``
takes ``[na nb nk]`` matrices (:class:`ArxOrders`, :mod:`nlsysid.identify.narx_orders`):
each output's equation is then its own least-squares problem on its own regressor columns
(MISO per output), and the free run feeds every output back.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from nlsysid.data import Trajectory
from nlsysid.identify.base import Identifier
from nlsysid.identify.constraints import NO_VALIDATION, RANDOM_STATE
from nlsysid.identify.narx_data import (
    NARX_CONSTRAINTS,
    Lags,
    fitted_record,
    free_run,
    input_regressors,
    pair_mask,
    prepare_fit,
    regressors,
    scaled_bound,
    validation_split,
)
from nlsysid.identify.narx_loops import linear_free_run_kernel
from nlsysid.identify.narx_orders import (
    OrderSpec,
    envelope,
    is_scalar,
    kept_columns,
    order_array,
    order_candidates,
)
from nlsysid.identify.structure import (
    best,
    check_can_choose,
    check_lag_grid,
    lag_candidates,
    search,
    validation_rmse,
)

__all__ = ["ARX", "ArxOrders", "lag_candidates", "linear_free_run"]


@dataclass(frozen=True)
class ArxOrders:
    """One candidate structure of an ARX fit.

    ``lags`` is the regressor (with orders per pair: their envelope); ``rows`` (None with
    scalar orders: every column, one joint least-squares problem) the columns, the
    constant included, that each output row's least-squares problem uses (MISO per
    output, as MATLAB's ``arx``); ``na``, ``nb``, ``nk`` the orders as reported (ints,
    or nested lists per pair).
    """

    lags: Lags
    rows: tuple[tuple[int, ...], ...] | None = None
    na: Any = None
    nb: Any = None
    nk: Any = None

    @property
    def size(self) -> int:
        """Total order (ties in the validation search go to the smaller)."""
        return int(np.sum(self.na)) + int(np.sum(self.nb))

    def n_parameters(self, n_outputs: int, n_inputs: int) -> int:
        """Unknowns of the largest per-row least-squares problem."""
        if self.rows is None:
            return self.lags.n_regressors(n_outputs, n_inputs) + 1
        return max(len(r) for r in self.rows)


def pair_orders(
    na: Any, nb: Any, nk: Any, n_outputs: int, n_inputs: int, who: str = "arx"
) -> ArxOrders:
    """The structure of orders per input-output pair (MATLAB ``arx``'s ``[na nb nk]``):
    ``na`` ``n_y x n_y``, ``nb`` and ``nk`` ``n_y x n_u`` (a scalar: every pair)."""
    a = order_array(
        who, "na", na, (n_outputs, n_outputs), "n_y x n_y: outputs x outputs"
    )
    b = order_array(who, "nb", nb, (n_outputs, n_inputs), "n_y x n_u: outputs x inputs")
    k = order_array(who, "nk", nk, (n_outputs, n_inputs), "n_y x n_u: outputs x inputs")
    env = envelope(a, b, k)
    const = env.n_regressors(n_outputs, n_inputs)
    rows = tuple(
        (*kept_columns(env, a[i], b[i], k[i], n_outputs, n_inputs), const)
        for i in range(n_outputs)
    )
    return ArxOrders(env, rows, a.tolist(), b.tolist(), k.tolist())


def linear_free_run(
    y0: NDArray,
    drive: NDArray,
    a: NDArray,
    na: int,
    mid: NDArray,
    half: NDArray,
) -> tuple[NDArray, int | None]:
    """Free run ``y(t) = drive(t) + a @ [y(t-1); ...; y(t-na)]`` in standardised units.

    ``y0`` (L, n_y) are the measured warm-up samples, ``drive`` (N, n_y) the precomputed
    input and constant part. Returns the outputs and the first sample that left the box
    ``mid - half < y < mid + half`` or became non-finite (None if none did). The loop is
    compiled (:func:`nlsysid.identify.narx_loops.linear_free_run_kernel`).
    """
    n, ny = drive.shape
    n_warm = y0.shape[0]
    y = np.empty((n, ny))
    y[:n_warm] = y0
    # a copy: the kernel shifts it in place
    hist = np.array(y0[n_warm - na : n_warm][::-1].ravel(), dtype=float)
    stop = linear_free_run_kernel(
        y,
        n_warm,
        hist,
        np.ascontiguousarray(drive, dtype=float),
        np.ascontiguousarray(a, dtype=float),
        np.asarray(mid - half, dtype=float).ravel(),
        np.asarray(mid + half, dtype=float).ravel(),
    )
    return y, (None if stop < 0 else int(stop))


class ARX(Identifier):
    """Linear ARX model with the regressors of N3ARX, fitted by least squares.

    Parameters
    ----------
    plant : Plant or None
        Unused (a black-box method); accepted so that every method takes ``plant=``.
    na, nb : int, matrix or None
        Output and input lags; None chooses them on the validation split from
        ``lag_grid`` (``na = nb`` when both are free). A matrix gives them per pair, as
        MATLAB's ``arx`` takes ``[na nb nk]``: ``na[i][j]`` lags of output ``j`` in the
        equation of output ``i`` (``n_y x n_y``), ``nb[i][k]`` lags of input ``k`` in it
        (``n_y x n_u``; 0: input ``k`` does not enter); each output's equation is then
        its own least-squares problem (MISO per output). A scalar is the same order for
        every pair (one joint problem, the same estimate).
    nk : int or matrix
        Input delay in samples: 1 (default) uses ``u(t-1), ...``; 0 adds ``u(t)`` as
        printed in Eq. 27 (no information under zero-order hold for a strictly proper
        plant); a measured plant with dead time takes its delay, ``u(t-nk), ...,
        u(t-nk-nb+1)`` (MATLAB ``arx``'s ``[na nb nk]``); an ``n_y x n_u`` matrix gives
        it per pair.
    lag_grid : tuple of int
        Candidate lags for the validation search.
    val_fraction : float
        Share of the training samples held out to choose the lags by free-run RMSE at
        those samples; the chosen model is then refitted on all training pairs.
    val_split : {"end", "random"}
        The last training samples in time (default, as in
        :class:`~nlsysid.identify.n3arx.N3ARX`), or a seeded random subset of them.
    random_state : int, Generator or None
        Seed of the random validation subset (only used with ``val_split="random"``
        when choosing lags).
    divergence_factor : float
        A free run whose output leaves the training output range widened by this factor
        (around its mid-point) stops with status ``"diverged"``.

    Attributes
    ----------
    na_, nb_, nk_ : int or list of list of int
        Chosen lags and delay (as given: per pair where the orders are matrices).
    lags_ : Lags
        The regressor: with orders per pair, their envelope (the largest ``na``, inputs
        from the smallest ``nk`` to the longest ``nk + nb - 1``).
    rows_ : tuple of tuple of int or None
        With orders per pair, the columns of ``coef_`` each output's equation uses (the
        others are zero); None with scalar orders.
    n_warmup_ : int
        ``max(na, nk + nb - 1)`` over the pairs: measured samples the free run starts
        from.
    coef_ : ndarray (n_y, na*n_y + nb*n_u + 1)
        Coefficients in standardised units, ``[A_1 .. A_na, B_0 .. B_{nb-1}, c]`` in the
        layout of ``lags_``.
    scaler_ : Standardiser
        Channel means and standard deviations of the training samples.
    grid_ : list of dict
        Validation results per candidate.

    References
    ----------
    L. Ljung, *System Identification: Theory for the User*, 2nd ed., Prentice Hall
    (1999), §4.2 (ARX model structure) and §7.3 (least-squares estimate).
    """

    name = "arx"
    _parameter_constraints: ClassVar[dict[str, Any]] = {
        "plant": NO_VALIDATION,
        **NARX_CONSTRAINTS,
        "na": [*NARX_CONSTRAINTS["na"], OrderSpec(0, 2, "an n_y x n_y matrix")],
        "nb": [*NARX_CONSTRAINTS["nb"], OrderSpec(0, 2, "an n_y x n_u matrix")],
        "nk": [*NARX_CONSTRAINTS["nk"], OrderSpec(0, 2, "an n_y x n_u matrix")],
        "random_state": RANDOM_STATE,
    }

    def __init__(
        self,
        plant: Any = None,
        *,
        na: Any = None,
        nb: Any = None,
        nk: Any = 1,
        lag_grid: tuple[int, ...] = (1, 2, 3),
        val_fraction: float = 0.2,
        val_split: str = "end",
        random_state: Any = 0,
        divergence_factor: float = 100.0,
    ) -> None:
        self.plant = plant
        self.na = na
        self.nb = nb
        self.nk = nk
        self.lag_grid = lag_grid
        self.val_fraction = val_fraction
        self.val_split = val_split
        self.random_state = random_state
        self.divergence_factor = divergence_factor

    # ------------------------------------------------------------------ fitting

    def _fit(self, trajectory: Trajectory, mask: NDArray) -> None:
        # orders of the wrong shape fail here, before any work
        cands = self._candidates(trajectory.n_outputs, trajectory.n_inputs)
        ys, us = prepare_fit(self, trajectory, mask)
        self.grid_: list[dict[str, Any]] = []
        orders = self._choose(cands, ys, us, mask) if len(cands) > 1 else cands[0]
        lags = orders.lags
        ok = pair_mask(mask, lags)
        self._check_enough(int(ok.sum()), orders.n_parameters(ys.shape[1], us.shape[1]))
        self.coef_ = self._lstsq(orders, ys, us, ok)
        self.na_, self.nb_, self.nk_ = orders.na, orders.nb, orders.nk
        self.lags_, self.rows_ = lags, orders.rows
        self.n_warmup_ = lags.max_lag
        self.n_pairs_ = int(ok.sum())

    def _candidates(self, n_outputs: int, n_inputs: int) -> list[ArxOrders]:
        """The structures to try: scalar orders as lags shared by every pair, or
        matrices per pair (:func:`pair_orders`)."""
        if all(v is None or is_scalar(v) for v in (self.na, self.nb, self.nk)):
            return [
                ArxOrders(Lags(a, b, self.nk), None, a, b, self.nk)
                for a, b in lag_candidates(self.na, self.nb, self.lag_grid)
            ]
        return [
            pair_orders(a, b, self.nk, n_outputs, n_inputs)
            for a, b in order_candidates(self.na, self.nb, self.lag_grid)
        ]

    def _choose(
        self, cands: list[ArxOrders], ys: NDArray, us: NDArray, mask: NDArray
    ) -> ArxOrders:
        """The lags with the lowest validation free-run RMSE (ties: fewer lags)."""
        check_can_choose(self.name, len(cands), self.val_fraction, "lags", "na and nb")
        fit_sel, val_sel = validation_split(
            mask,
            self.val_fraction,
            self.val_split,
            np.random.default_rng(self.random_state),
        )
        end = int(np.flatnonzero(mask)[-1]) + 1

        def evaluate(i: int) -> float:
            self.grid_.append(self._try(cands[i], ys, us, mask, fit_sel, val_sel, end))
            return self.grid_[-1]["val_rmse_scaled"]

        scores = search(len(cands), 1, "grid", evaluate)
        usable = {
            i: v for i, v in scores.items() if self.grid_[i]["status"] != "skipped"
        }
        if not usable:
            n_reg = min(c.n_parameters(ys.shape[1], us.shape[1]) for c in cands)
            self._check_enough(max(g["n_pairs"] for g in self.grid_), n_reg)
        return cands[best(usable, tiebreak=lambda i: cands[i].size)]

    def _lstsq(
        self, orders: ArxOrders, ys: NDArray, us: NDArray, ok: NDArray
    ) -> NDArray:
        """Least squares on the one-step pairs ``ok``: jointly for scalar orders, one
        problem per output row (its own columns, the others zero) for orders per pair."""
        phi = regressors(ys, us, orders.lags, constant=True)
        if orders.rows is None:
            theta, *_ = np.linalg.lstsq(phi[ok], ys[ok], rcond=None)
            return theta.T
        phi_ok, y_ok = phi[ok], ys[ok]
        coef = np.zeros((ys.shape[1], phi.shape[1]))
        for i, cols in enumerate(orders.rows):
            sel = list(cols)
            coef[i, sel], *_ = np.linalg.lstsq(phi_ok[:, sel], y_ok[:, i], rcond=None)
        return coef

    def _try(
        self,
        orders: ArxOrders,
        ys: NDArray,
        us: NDArray,
        mask: NDArray,
        fit_sel: NDArray,
        val_sel: NDArray,
        end: int,
    ) -> dict[str, Any]:
        """Fit on the fitting pairs; free-run RMSE at the validation samples."""
        lags = orders.lags
        fit_ok = pair_mask(mask, lags) & fit_sel
        n_par = orders.n_parameters(ys.shape[1], us.shape[1])
        row: dict[str, Any] = {
            "na": orders.na,
            "nb": orders.nb,
            "n_pairs": int(fit_ok.sum()),
        }
        if fit_ok.sum() < n_par:
            return row | {
                "status": "skipped",
                "val_rmse_scaled": np.inf,
                "val_rmse": None,
            }
        coef = self._lstsq(orders, ys, us, fit_ok)
        rmse_s, _ = validation_rmse(
            lambda y_, u_: self._run(coef, lags, y_, u_),
            ys,
            us,
            val_sel,
            end,
            lags.max_lag,
        )
        if rmse_s is None:
            return row | {
                "status": "diverged",
                "val_rmse_scaled": np.inf,
                "val_rmse": None,
            }
        return row | {
            "status": "ok",
            "val_rmse_scaled": float(rmse_s.mean()),
            "val_rmse": (rmse_s * self.scaler_.y_std).tolist(),
        }

    def _run(
        self, coef: NDArray, lags: Lags, ys: NDArray, us: NDArray
    ) -> tuple[NDArray, int | None]:
        ny = ys.shape[1]
        n_y_reg = lags.na * ny
        a, b, c = coef[:, :n_y_reg], coef[:, n_y_reg:-1], coef[:, -1]
        drive = np.nan_to_num(input_regressors(us, lags.nb, lags.nk)) @ b.T + c
        mid_s, half_s = scaled_bound(self)
        return linear_free_run(ys[: lags.max_lag], drive, a, lags.na, mid_s, half_s)

    def _check_hyperparameters(self) -> None:
        check_lag_grid(self)

    def check_plant(self, plant: Any) -> None:
        """Orders per pair must have the plant's shape (checked before any simulation;
        the fit checks them against the data's channels again)."""
        if hasattr(plant, "n_outputs") and hasattr(plant, "n_inputs"):
            self._candidates(plant.n_outputs, plant.n_inputs)

    # ------------------------------------------------------------------ simulation

    def _simulate(self, trajectory: Trajectory) -> Trajectory:
        return free_run(self, trajectory, self.coef_)

    def predict_one_step(self, trajectory: Trajectory) -> NDArray:
        """One-step-ahead predictions (series-parallel; labelled as such in reports).

        The first ``n_warmup_`` rows are the measurements.
        """
        lags, ys, us = fitted_record(self, trajectory)
        phi = regressors(ys, us, lags, constant=True)
        pred = trajectory.y.copy()
        k = lags.max_lag
        pred[k:] = self.scaler_.y_inverse(phi[k:] @ self.coef_.T)
        return pred

    # ------------------------------------------------------------------ reports

    def physical_coefficients(self) -> dict[str, NDArray]:
        """``A_i`` (n_a, n_y, n_y), ``B_j`` (n_b, n_y, n_u), ``c`` (n_y,) in physical
        units: ``y(t) = c + sum_i A_i y(t-i) + sum_j B_j u(t-nk-j)``.

        With orders per pair, ``n_a``, ``n_b`` and ``nk`` are those of the envelope
        ``lags_`` and a pair's coefficients outside its own orders are zero (MATLAB's
        ``A(q)``, ``B(q)`` polynomial matrices, written lag by lag).
        """
        self._check_fitted()
        sc = self.scaler_
        ny, nu = self.n_outputs_, self.n_inputs_
        na, nb = self.lags_.na, self.lags_.nb
        n_y_reg = na * ny
        a = self.coef_[:, :n_y_reg].reshape(ny, na, ny).transpose(1, 0, 2)
        b = self.coef_[:, n_y_reg:-1].reshape(ny, nb, nu).transpose(1, 0, 2)
        a_p = a * sc.y_std[None, :, None] / sc.y_std[None, None, :]
        b_p = b * sc.y_std[None, :, None] / sc.u_std[None, None, :]
        c_p = sc.y_mean + sc.y_std * self.coef_[:, -1]
        c_p = (
            c_p
            - np.einsum("iab,b->a", a_p, sc.y_mean)
            - np.einsum("iab,b->a", b_p, sc.u_mean)
        )
        return {"A": a_p, "B": b_p, "c": c_p}

    def summary(self) -> dict[str, Any]:
        """Lags, the equation in physical units, the validation grid."""
        self._check_fitted()
        pc = self.physical_coefficients()
        eq = None
        lags = self.lags_
        if self.n_outputs_ == 1 and self.n_inputs_ == 1:
            terms = [f"{pc['c'][0]:.6g}"]
            terms += [f"{pc['A'][i, 0, 0]:+.6g} y(t-{i + 1})" for i in range(lags.na)]
            terms += [
                f"{pc['B'][j, 0, 0]:+.6g} u(t-{lags.nk + j})"
                if lags.nk + j
                else f"{pc['B'][j, 0, 0]:+.6g} u(t)"
                for j in range(lags.nb)
            ]
            eq = "y(t) = " + " ".join(terms)
        out = {
            "method": self.name,
            "na": self.na_,
            "nb": self.nb_,
            "nk": self.nk_,
            "n_warmup": self.n_warmup_,
            "n_parameters": self.complexity(),
            "n_pairs": self.n_pairs_,
            "equation": eq,
            "A": pc["A"].tolist(),
            "B": pc["B"].tolist(),
            "c": pc["c"].tolist(),
            "validation_grid": [
                {
                    k: (v if not isinstance(v, float) or np.isfinite(v) else None)
                    for k, v in g.items()
                }
                for g in self.grid_
            ],
        }
        if self.rows_ is not None:
            # the layout of A and B: B_j multiplies u(t - nk - j) of this envelope
            out["envelope"] = {"na": lags.na, "nb": lags.nb, "nk": lags.nk}
        return out

    def complexity(self) -> int:
        """Number of coefficients (including the constants; with orders per pair, those
        of each output's own equation)."""
        self._check_fitted()
        if self.rows_ is not None:
            return int(sum(len(r) for r in self.rows_))
        return int(self.coef_.size)
