"""Output-error refinement of a sparse model: its free-run error minimised (Eq. 12).

Regression on noisy states (derivatives or their weak form) is an *equation-error* fit: the
library is evaluated on noisy states, so its coefficients are biased (errors in
variables). Once the support is chosen, the active coefficients and the initial state are
refined on the *simulation* error of the training record, the criterion of MATLAB's
``nlgreyest``/``pem`` (output error), which measurement noise does not bias. The search is
trust-region reflective (:func:`search`). The Jacobian comes from forward sensitivities
integrated with the state as one stacked ODE (as NL2SQ's,
:mod:`nlsysid.identify.sensitivity`): for ``dx/dt = Ξ θ(x, u)``,

.. math::

    \\dot S = \\frac{\\partial f}{\\partial x} S + \\frac{\\partial f}{\\partial q}, \\qquad
    \\frac{\\partial f_i}{\\partial ξ_{ij}} = θ_j(x, u), \\qquad
    S(0) = \\frac{\\partial x_0}{\\partial q}.

The residuals are those of the sweep's score (per state, divided by its training std, on
the selection window's training samples), so a refined error compares with an unrefined
one. Each coefficient moves relative to its start (``ξ = ξ_0 (1 + q)``) and the initial
state in units of the state's std; the iterations are bounded by a count, not a clock.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import OptimizeResult, least_squares

from nlsysid.identify.sindy.elimination import elimination_order, reduced_step
from nlsysid.identify.sindy.rhs import FeatureRHS, _Stop
from nlsysid.identify.sindy.selection import SelectionWindow, choose, slack
from nlsysid.identify.sindy.stability import check_starts, is_stable, seed_of
from nlsysid.simulate import integrate_zoh

#: refined parameters (active coefficients plus initial states) beyond which a support is
#: left as the regression gave it (status "skipped")
MAX_PARAMETERS = 80
#: right-hand-side evaluations per sample of one stacked integration (plus a fixed part)
_EVALS_PER_SAMPLE = 20
_EVALS_FIXED = 4_000
#: refinements of further candidates when every refined model fails the stability check
_STABILITY_TRIES = 3


def search(
    resid: Callable[[NDArray], NDArray],
    jac: Callable[[NDArray], NDArray],
    q0: NDArray,
    max_nfev: int,
) -> OptimizeResult:
    """Minimise ``||resid(q)||²`` from ``q0``: trust-region reflective, Jacobian-scaled.

    Not MINPACK's ``lm``: collinear library columns make this Jacobian rank-deficient,
    and there ``lm``'s first step depends on memory it never wrote, so a rerun of the
    same fit can take another path.
    """
    return least_squares(
        resid, q0, jac=jac, method="trf", max_nfev=int(max_nfev), x_scale="jac"
    )


@dataclass(frozen=True)
class Refined:
    """The outcome of :func:`refine_output_error`.

    Attributes
    ----------
    coef : ndarray (n_x, n_features)
        Refined coefficients (same support as the start).
    x0 : ndarray (n_x,)
        Refined initial state of the training window.
    error : float
        Free-run error of the refined model (the sweep's score).
    start_error : float
        The same for the start.
    status : {"ok", "diverged", "skipped"}
        ``"diverged"`` when even the start does not simulate; ``"skipped"`` when the
        support has more than :data:`MAX_PARAMETERS` parameters (left as it was).
    n_iter : int
        Residual evaluations used.
    jac, q : ndarray or None
        The residuals' Jacobian at the returned parameters ``q`` (coefficients in the
        order of ``np.nonzero(coef)``, then the initial states), for
        :func:`~nlsysid.identify.sindy.elimination.elimination_order`; None when not
        refined.
    zero_at, q_scale : ndarray or None
        The value of each coefficient parameter at which its term is zero, and the
        parameter's scale (a coefficient is ``start + q_scale q``).
    """

    coef: NDArray
    x0: NDArray
    error: float
    start_error: float
    status: str
    n_iter: int
    jac: NDArray | None = None
    q: NDArray | None = None
    zero_at: NDArray | None = None
    q_scale: NDArray | None = None


def _simulate(
    rhs: FeatureRHS,
    window: SelectionWindow,
    x0: NDArray,
    q_scale: NDArray,
    x0_scale: NDArray,
    rows: NDArray,
    cols: NDArray,
    *,
    bound: NDArray,
    rtol: float,
    atol: NDArray,
) -> tuple[NDArray, NDArray, bool]:
    """States and sensitivities on the window; ``ok`` False when the run failed."""
    n = x0.size
    n_c = q_scale.size
    nq = n_c + n
    forcing = np.zeros((n, nq))
    idx = np.arange(n_c)

    def f(tt: float, z: NDArray, uk: NDArray) -> NDArray:
        rhs._count()
        xx = z[:n]
        s = z[n:].reshape(nq, n).T
        th = rhs.features(xx, uk)
        dz = np.empty_like(z)
        dz[:n] = rhs.coef @ th
        forcing[rows, idx] = th[cols] * q_scale
        dz[n:] = (rhs.jac(xx, uk) @ s + forcing).T.ravel()
        return dz

    eye = np.eye(nq + 1)

    def jac(z: NDArray, uk: NDArray) -> NDArray:
        return np.kron(eye, rhs.jac(z[:n], uk))

    s0 = np.zeros((n, nq))
    s0[:, n_c:] = np.diag(x0_scale)
    z0 = np.concatenate([x0, s0.T.ravel()])
    rhs.arm(_EVALS_FIXED + _EVALS_PER_SAMPLE * window.t.size, None, None)
    bound_z = np.concatenate([bound, np.full(n * nq, np.inf)])
    atol_z = np.concatenate([atol, np.tile(atol * 1e3, nq)])
    try:
        z, status, _ = integrate_zoh(
            f, window.t, window.u, z0, jac=jac, rtol=rtol, atol=atol_z, bound=bound_z
        )
    except _Stop:
        status = "diverged"
        z = np.full((window.t.size, z0.size), np.nan)
    ok = status == "ok" and bool(np.all(np.isfinite(z)))
    return z[:, :n], z[:, n:].reshape(-1, nq, n).transpose(0, 2, 1), ok


def refine_output_error(
    rhs: FeatureRHS,
    window: SelectionWindow,
    *,
    bound: NDArray,
    x_scale: NDArray,
    rtol: float = 1e-6,
    max_nfev: int = 30,
) -> Refined:
    """Minimise the window's free-run error over ``rhs``'s coefficients and ``x0``.

    Parameters
    ----------
    rhs : FeatureRHS
        The model on its active columns (its ``coef`` is the start; it is changed in
        place during the fit and left at the refined values).
    window : SelectionWindow
        The training window and its scored samples (the sweep's).
    bound, x_scale : ndarray (n_x,)
        The model's divergence bound and typical state magnitudes (tolerances).
    rtol : float
        Integrator tolerance.
    max_nfev : int
        Residual evaluations of the least-squares search.
    """
    coef0 = rhs.coef.copy()
    rows, cols = np.nonzero(coef0)
    q_scale = np.abs(coef0[rows, cols])
    sd_all = np.ones(window.x0.size)
    sd_all[window.cols] = window.sd
    x0_scale = np.where(np.isfinite(sd_all), sd_all, 1.0)
    m = window.mask
    n_scored = max(int(m.sum()), 1)
    obs = window.x[m][:, window.cols]
    atol = 1e-3 * rtol * np.asarray(x_scale, float)
    cache: dict[bytes, tuple[NDArray, NDArray, bool]] = {}

    def unpack(q: NDArray) -> NDArray:
        rhs.coef = coef0.copy()
        rhs.coef[rows, cols] = coef0[rows, cols] + q_scale * q[: rows.size]
        return window.x0 + x0_scale * q[rows.size :]

    def run(q: NDArray) -> tuple[NDArray, NDArray, bool]:
        key = q.tobytes()
        if key not in cache:
            cache.clear()
            x0 = unpack(q)
            cache[key] = _simulate(
                rhs,
                window,
                x0,
                q_scale,
                x0_scale,
                rows,
                cols,
                bound=bound,
                rtol=rtol,
                atol=atol,
            )
        return cache[key]

    def resid(q: NDArray) -> NDArray:
        x, _, ok = run(q)
        if not ok:
            return np.full(obs.size, 1e3)
        return ((x[m][:, window.cols] - obs) / window.sd).ravel() / math.sqrt(n_scored)

    def jac(q: NDArray) -> NDArray:
        _, s, ok = run(q)
        if not ok:
            return np.zeros((obs.size, q.size))
        js = s[m][:, window.cols, :] / window.sd[None, :, None]
        return js.reshape(-1, q.size) / math.sqrt(n_scored)

    def error(r: NDArray) -> float:
        e = r.reshape(-1, len(window.cols)) * math.sqrt(n_scored)
        return float(np.mean(np.sqrt(np.mean(e**2, axis=0))))

    q0 = np.zeros(rows.size + window.x0.size)
    r0 = resid(q0)
    if not run(q0)[2]:
        unpack(q0)
        return Refined(coef0, window.x0.copy(), math.inf, math.inf, "diverged", 1)
    res = search(resid, jac, q0, max_nfev)
    r1 = resid(res.x)
    q_end = res.x
    if not run(res.x)[2] or error(r1) > error(r0):
        q_end, r1 = q0, r0
    j_end = jac(q_end)
    x0 = unpack(q_end)
    zero_at = -np.sign(coef0[rows, cols])
    return Refined(
        rhs.coef.copy(),
        x0,
        error(r1),
        error(r0),
        "ok",
        res.nfev,
        j_end,
        q_end,
        zero_at,
        q_scale,
    )


def _refine_one(
    est: Any, c: dict[str, Any], window: SelectionWindow
) -> tuple[dict[str, Any], NDArray, Refined]:
    """One candidate's refinement: its record, full coefficients and the outcome."""
    active = np.flatnonzero(np.any(c["coef"] != 0, axis=0))
    rhs = est._rhs(c["coef"])
    n_q = int(np.count_nonzero(c["coef"])) + rhs.coef.shape[0]
    if n_q > MAX_PARAMETERS:
        # the stacked sensitivity system has n_x (1 + n_q) states and a dense
        # Jacobian: past this size one refinement costs minutes
        out = Refined(c["coef"][:, active], window.x0, c["err"], c["err"], "skipped", 0)
    else:
        out = refine_output_error(
            rhs,
            window,
            bound=est.bound_,
            x_scale=est.x_scale_,
            rtol=max(est.rtol, 1e-6),
            max_nfev=int(est.refine_nfev),
        )
    coef = np.zeros_like(c["coef"])
    coef[:, active] = out.coef
    record = {
        "lambda": c["lambda"],
        "segment_ends": c["segment_ends"],
        "n_active": int(np.count_nonzero(coef)),
        "start_error": out.start_error,
        "train_error": out.error,
        "status": c["status"] if out.status == "skipped" else out.status,
        "refinement": "skipped" if out.status == "skipped" else "done",
        "n_eval": out.n_iter,
    }
    return record, coef, out


def _eliminate(
    est: Any,
    records: list[dict[str, Any]],
    coefs: list[NDArray],
    outs: list[Refined],
    window: SelectionWindow,
) -> None:
    """Backward elimination from the current choice, ``n_prune`` refinements at most.

    The terms whose removal the Gauss-Newton model predicts to keep the error within the
    parsimony slack (:func:`~nlsysid.identify.sindy.elimination.elimination_order`) are
    removed together and the rest refined; a reduced model whose actual error leaves the
    slack is kept as a record (never chosen) and the next try removes half as many.
    Appends to ``records, coefs, outs``.
    """
    n_cols = len(window.cols)
    budget = int(est.n_prune)
    k_max: int | None = None
    while budget > 0:
        best = choose(records, est.parsimony)
        k = records.index(best)
        out = outs[k]
        if out.jac is None or best["status"] != "ok":
            return
        limit = slack(records, est.parsimony)
        # the mean per-state error is at most the RMS over states: a safe prediction
        max_sse = n_cols * limit**2 - float(n_cols * best["train_error"] ** 2)
        n_coef = out.zero_at.size
        order, _ = elimination_order(out.jac, out.q, out.zero_at, n_coef, max_sse)
        if k_max is not None:
            order = order[:k_max]
        if not order:
            return
        # the reduced model starts where the Gauss-Newton model puts its optimum
        step = reduced_step(out.jac, out.q, out.zero_at, order)
        rows, cols = np.nonzero(coefs[k])
        coef = coefs[k].copy()
        coef[rows, cols] += out.q_scale * step[:n_coef]
        coef[rows[order], cols[order]] = 0.0
        if not np.any(coef):
            return
        budget -= 1
        cand = {**best, "coef": coef, "err": best["train_error"]}
        record, full, new = _refine_one(est, cand, window)
        record["refinement"] = f"eliminated {len(order)}"
        records.append(record)
        coefs.append(full)
        outs.append(new)
        ok = record["status"] == "ok" and record["train_error"] <= limit
        if not ok:
            record["status"] = (
                "rejected" if record["status"] == "ok" else record["status"]
            )
            if len(order) == 1:
                return
            k_max = len(order) // 2
        else:
            k_max = None


def _n_parameters(c: dict[str, Any]) -> int:
    """Refined parameters of a candidate: its active coefficients plus the initial states."""
    return int(np.count_nonzero(c["coef"])) + c["coef"].shape[0]


def _by_size(distinct: list[dict[str, Any]], denser_than: int) -> list[dict[str, Any]]:
    """The best candidate of each support size below ``denser_than``, sparse first.

    Candidates that diverged before refinement (the refinement needs a start that
    simulates), the empty model and those past :data:`MAX_PARAMETERS` are left out; in a
    size, a completed free run ranks before a pruned one (whose error is a lower bound),
    then the lower error.
    """
    best: dict[int, dict[str, Any]] = {}
    for c in distinct:
        n = c["n_active"]
        if c["status"] == "diverged" or not 0 < n < denser_than:
            continue
        if _n_parameters(c) > MAX_PARAMETERS:
            continue
        rank = (c["status"] != "ok", c["err"])
        if n not in best or rank < (best[n]["status"] != "ok", best[n]["err"]):
            best[n] = c
    return [best[n] for n in sorted(best)]


def _search_sparsity(
    est: Any,
    sizes: list[dict[str, Any]],
    window: SelectionWindow,
    done: tuple[list[dict[str, Any]], list[NDArray], list[Refined]],
    budget: int,
) -> None:
    """Bisection over support sizes for the sparsest one refined within the slack.

    ``sizes`` holds one candidate per support size, sparse first (:func:`_by_size`);
    ``done`` the refinements so far (the sweep's choice first, the densest), appended to.
    A size whose refined free-run error is within the parsimony slack of the refined
    models (:func:`~nlsysid.identify.sindy.selection.slack`) moves the upper end down,
    one outside it the lower end up; at most ``budget`` refinements. Refined error is
    not exactly monotone in the size, so the bisection is a count-bounded search and the
    parsimony rule still chooses among every refined model.
    """
    records, coefs, outs = done
    lo, hi = 0, len(sizes)  # sizes[hi:] are known within the slack (the choice is)
    while lo < hi and budget > 0:
        mid = (lo + hi) // 2
        record, coef, out = _refine_one(est, sizes[mid], window)
        record["refinement"] = "sparsity"
        records.append(record)
        coefs.append(coef)
        outs.append(out)
        budget -= 1
        within = record["status"] == "ok" and record["train_error"] <= slack(
            records, est.parsimony
        )
        if within:
            hi = mid
        else:
            lo = mid + 1


def refine_candidates(
    est: Any,
    distinct: list[dict[str, Any]],
    chosen: dict[str, Any],
    window: SelectionWindow,
    problems: dict[str, dict[str, NDArray]],
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Output-error refinement of the sweep's candidates, then the choice again.

    ``refine_pool="best"``: the sweep's choice and the ``n_refine - 1`` next-best
    simulating supports (by their free-run error before refinement) are refined
    (:func:`~nlsysid.identify.sindy.refine.refine_output_error`).
    ``refine_pool="sparsity"``: the sweep's choice, then a bisection over the sparser
    support sizes of the sweep (:func:`_search_sparsity`), ``n_refine`` refinements in
    all: a sparse candidate that simulates badly before refinement can still reach the
    noise floor after it. Then terms are eliminated from the best of them
    (:func:`_eliminate`, ``n_prune`` refinements); the parsimony rule chooses among the
    refined models by their free-run error, among those that pass the stability check
    when ``stability_starts`` > 0 (:func:`_stable_choice`).
    """
    same = [
        c
        for c in distinct
        if c["lambda"] == chosen["lambda"]
        and c["segment_ends"] == chosen["segment_ends"]
        and c.get("stage") == chosen.get("stage")
    ][:1]
    sparsity = est.refine_pool == "sparsity"
    rest = sorted(
        (c for c in distinct if c not in same and c["status"] != "diverged"),
        key=lambda c: (c["err"], c["n_active"]),
    )
    pool = same if sparsity and same else (same + rest)[: int(est.n_refine)]
    records, coefs, outs = [], [], []
    for c in pool:
        record, coef, out = _refine_one(est, c, window)
        records.append(record)
        coefs.append(coef)
        outs.append(out)
    if sparsity and same:
        sizes = _by_size(distinct, same[0]["n_active"])
        budget = int(est.n_refine) - len(pool)
        _search_sparsity(est, sizes, window, (records, coefs, outs), budget)
    if int(est.n_prune) > 0:
        _eliminate(est, records, coefs, outs, window)
    if int(est.stability_starts) > 0:
        best = _stable_choice(est, same + rest, (records, coefs, outs), window)
    else:
        best = choose(records, est.parsimony)
    k = records.index(best)
    for r in records:
        r["chosen"] = r is best
    est.refined_ = records
    prob = problems[best["segment_ends"]]
    coef = coefs[k]
    coef_s = coef * prob["cs"][None, :] / prob["ds"][:, None]
    return {**best, "stage": "refined"}, {"coef": coef, "coef_s": coef_s}


def _stable_choice(
    est: Any,
    ranked: list[dict[str, Any]],
    pool: tuple[list[dict[str, Any]], list[NDArray], list[Refined]],
    window: SelectionWindow,
) -> dict[str, Any]:
    """The parsimony rule's choice among the refined models that stay bounded from other
    initial states of the training record (:mod:`~nlsysid.identify.sindy.stability`).

    A refined model that fails is marked ``"unstable"`` and the rule applied again. When
    none is left, the next candidates of ``ranked`` (the sweep's, by their free-run error
    before refinement) are refined, :data:`_STABILITY_TRIES` at most; then the first
    candidate of ``ranked`` that passes is taken as the sweep gave it (the empty model
    always passes). When nothing passes, the rule's choice stands, marked ``"unstable"``.
    Appends to ``pool``'s ``records, coefs`` (and ``outs`` for each refinement; the
    elimination, their only reader, has run).
    """
    records, coefs, outs = pool
    starts = check_starts(window, int(est.stability_starts), seed_of(est.random_state))
    checked: dict[int, bool] = {}
    done = {(r["lambda"], r["segment_ends"]) for r in records}
    fresh = [c for c in ranked if (c["lambda"], c["segment_ends"]) not in done]
    first = choose(records, est.parsimony)
    tries = 0
    while True:
        best = choose(records, est.parsimony)
        k = records.index(best)
        if best["status"] == "ok":
            if k not in checked:
                checked[k] = is_stable(est, coefs[k], window, starts)
            if checked[k]:
                return best
            best["status"] = "unstable"
            continue
        if tries >= _STABILITY_TRIES or not fresh:
            break
        record, coef, out = _refine_one(est, fresh.pop(0), window)
        records.append(record)
        coefs.append(coef)
        outs.append(out)
        tries += 1
    for c in fresh:
        if is_stable(est, c["coef"], window, starts):
            record = {
                "lambda": c["lambda"],
                "segment_ends": c["segment_ends"],
                "n_active": int(c["n_active"]),
                "start_error": c["err"],
                "train_error": c["err"],
                "status": "ok",
                "refinement": "none (stability check)",
                "n_eval": 0,
            }
            records.append(record)
            coefs.append(c["coef"])
            return record
    return first
