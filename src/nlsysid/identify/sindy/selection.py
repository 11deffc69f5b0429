"""Step 5 of the kSINDYc/SINDYc fit: λ by the sweep of Algorithm 1, scored by free runs.

A coarse log-spaced grid of ``n_coarse`` values on ``[lambda_min, lambda_max]`` ⊂ (0, 10]
(per derivative variant), then ``n_fine`` values log-spaced strictly between the
neighbours of the best coarse candidate. Each distinct support (same support ⇒ same OLS
coefficients, so it is simulated once) is scored by its **free-run simulation error on the
training samples**, not by derivative R²: simulated from the first training sample's state
under the record's input, the RMSE over the training samples per state divided by the
state's training std, averaged over the scored states. The choice is the sparsest
candidate within ``parsimony`` (relative) plus 1e-3 (absolute: 0.1 % of a std) of the
smallest error, ties to the larger λ. The sweep's free runs only rank candidates, so they
are integrated at ``max(rtol, 1e-6)``, in pieces: a candidate whose error so far already
exceeds that slack is stopped (``"pruned"``: it cannot be chosen any more).

The free runs cover at most ``select_samples`` samples from the first training sample
(:class:`SelectionWindow`): the regression uses every sample, but without the cap the
selection cost grows as N times the number of distinct supports, and that number grows
with N (``python -m bench.bench_sindy_window``). Every record of the paper's grid is far shorter,
so the cap changes none of its fits.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from nlsysid.identify.sindy.regression import stlsq

#: absolute slack of the parsimony rule, in units of a state's training std
_PARSIMONY_ABS = 1e-3
#: the sweep's free runs only rank candidates: a looser tolerance is enough
_SWEEP_RTOL = 1e-6

#: ``run(coef, t, u, x0, rtol, on_chunk=...) -> (x, status, message)``: a free run
FreeRun = Callable[..., tuple[NDArray, str, str]]
#: ``score(coef, slack) -> (error, status)``: a candidate's free-run training error
Score = Callable[[NDArray, float], tuple[float, str]]


class SweepSettings(Protocol):
    """What the sweep reads of the estimator (its hyperparameters of the same names)."""

    threshold: float | None
    lambda_min: float
    lambda_max: float
    n_coarse: int
    n_fine: int
    parsimony: float
    alpha_: float  # the resolved ridge weight
    max_iter: int


@dataclass(frozen=True)
class SelectionWindow:
    """The training free run that scores a candidate: grid, inputs, start, scored samples.

    Attributes
    ----------
    t, u, x : ndarray
        The window of the record (at most ``select_samples`` samples from the first
        training sample).
    x0 : ndarray (n_x,)
        The state at the first training sample, where the free run starts.
    mask : ndarray of bool
        The scored samples: the training samples of the window but its first.
    sd : ndarray (len(cols),)
        Training std of each scored state (its training range where the std is 0).
    cols : list of int
        The scored states (all, or the outputs only).
    """

    t: NDArray
    u: NDArray
    x0: NDArray
    mask: NDArray
    x: NDArray
    sd: NDArray
    cols: list[int]

    @classmethod
    def build(
        cls,
        t: NDArray,
        x: NDArray,
        u: NDArray,
        mask: NDArray,
        select_samples: int | None,
        cols: list[int],
        x_range: NDArray,
    ) -> SelectionWindow:
        """The window of ``select_samples`` (None: all) grid points from the first
        training sample; ``x_range`` replaces a zero training std."""
        k0 = int(np.flatnonzero(mask)[0])
        k1 = t.size if select_samples is None else k0 + int(select_samples)
        sd = np.std(x[mask], axis=0)
        m = mask[k0:k1].copy()
        m[0] = False  # the initial state is given, not predicted
        return cls(
            t=t[k0:k1],
            u=u[k0:k1],
            x0=x[k0],
            mask=m,
            x=x[k0:k1],
            sd=np.where(sd > 0, sd, x_range)[cols],
            cols=cols,
        )


def free_run_error(
    run: FreeRun,
    window: SelectionWindow,
    coef: NDArray,
    rtol: float,
    slack: float = math.inf,
) -> tuple[float, str]:
    """Free-run error of ``coef`` on the window's scored samples, and its status.

    Integrated in chunks; once the error accumulated so far already exceeds ``slack``
    (a lower bound on the final error, since squared errors only add up) the run stops
    as ``"pruned"``: such a candidate can no longer be chosen. ``rtol`` is the model's
    tolerance, loosened to 1e-6.
    """
    cols, m, sd = window.cols, window.mask, window.sd
    n_scored = int(m.sum())
    if n_scored == 0:
        return 0.0, "ok"
    state: dict[str, Any] = {"sse": np.zeros(len(cols)), "pruned": False}

    def on_chunk(a: int, b: int, xs: NDArray) -> bool:
        mm = m[a + 1 : b + 1]
        e = xs[1:][mm][:, cols] - window.x[a + 1 : b + 1][mm][:, cols]
        state["sse"] += np.sum(e**2, axis=0)
        bound = float(np.mean(np.sqrt(state["sse"] / n_scored) / sd))
        if bound > slack:
            state["pruned"] = True
            return False
        return True

    _, status, _ = run(
        coef, window.t, window.u, window.x0, max(rtol, _SWEEP_RTOL), on_chunk=on_chunk
    )
    err = float(np.mean(np.sqrt(state["sse"] / n_scored) / sd))
    if state["pruned"]:
        return err, "pruned"
    if status != "ok":
        return math.inf, "diverged"
    return err, "ok"


def slack(sweep: list[dict[str, Any]], parsimony: float) -> float:
    """The error below which a candidate can still be chosen (it only shrinks)."""
    errs = [r["train_error"] for r in sweep if r["status"] == "ok"]
    if not errs:
        return math.inf
    return min(errs) * (1.0 + parsimony) + _PARSIMONY_ABS


def choose(sweep: list[dict[str, Any]], parsimony: float) -> dict[str, Any]:
    """Sparsest candidate within the parsimony slack of the best error (larger λ wins).

    The empty model (every equation zero) is not a sparse answer but no answer: when a
    non-empty candidate simulates better, the rule is applied to the non-empty ones.
    """
    limit = slack(sweep, parsimony)
    ok = [r for r in sweep if r["status"] == "ok" and r["train_error"] <= limit]
    if not ok:  # every candidate diverged: the sparsest, as a result
        ok = list(sweep)
    best = min(ok, key=lambda r: (r["n_active"], -r["lambda"]))
    if best["n_active"] == 0:
        # an empty model is chosen only when no non-empty one simulates better
        better = [
            r
            for r in sweep
            if r["status"] == "ok"
            and r["n_active"] > 0
            and r["train_error"] < best["train_error"]
        ]
        if better:
            limit = slack(better, parsimony)
            best = min(
                (r for r in better if r["train_error"] <= limit),
                key=lambda r: (r["n_active"], -r["lambda"]),
            )
    return best


def sweep_lambda(
    problems: dict[str, dict[str, NDArray]],
    score: Score,
    settings: SweepSettings,
    distinct: list[dict[str, Any]] | None = None,
) -> tuple[list[dict[str, Any]], dict[str, Any], dict[str, Any]]:
    """Fit every λ of the sweep (or ``threshold`` alone) on every derivative variant.

    Parameters
    ----------
    problems : dict
        Per derivative variant (``"dropped"``, ``"kept"``), the scaled problem
        (:func:`~nlsysid.identify.sindy.regression.scaled_problem`).
    score : callable
        ``score(coef, slack)``: free-run training error and status of physical
        coefficients (:func:`free_run_error`).
    settings : SweepSettings
        The estimator: ``threshold`` (a fixed λ, stage ``"fixed"``; None: the
        coarse-then-fine sweep), the grid ``lambda_min, lambda_max, n_coarse, n_fine``,
        the parsimony rule's ``parsimony``, STLSQ's ridge ``alpha_`` (resolved) and
        ``max_iter``.

    Returns
    -------
    sweep : list of dict
        ``stage, lambda, segment_ends, n_active, train_error, status`` per λ tried.
    chosen : dict
        The chosen record of ``sweep``.
    fitted : dict
        Its coefficients: ``coef_s`` (scaled) and ``coef`` (physical).

    With ``distinct`` (a list) given, it is filled with one record per distinct support
    tried (:func:`candidates`), for a second stage that rescores them.
    """
    threshold, parsimony = settings.threshold, settings.parsimony
    lambda_min, lambda_max = settings.lambda_min, settings.lambda_max
    svd_cache: dict[Any, Any] = {}
    fitted: dict[tuple[str, bytes], dict[str, Any]] = {}
    sweep: list[dict[str, Any]] = []

    def try_lambda(variant: str, lam: float, stage: str) -> None:
        prob = problems[variant]
        coef_s = stlsq(
            prob["a"],
            prob["b"],
            lam,
            alpha=settings.alpha_,
            max_iter=settings.max_iter,
            svd_cache=svd_cache,
        )
        key = (variant, (coef_s != 0).tobytes())
        if key not in fitted:
            coef = coef_s * prob["ds"][:, None] / prob["cs"][None, :]
            err, status = score(coef, slack(sweep, parsimony))
            fitted[key] = {"coef_s": coef_s, "coef": coef, "err": err, "status": status}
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

    if threshold is not None:
        for variant in problems:
            try_lambda(variant, float(threshold), "fixed")
    else:
        lo, hi = math.log10(lambda_min), math.log10(lambda_max)
        for variant in problems:
            for lam in np.logspace(lo, hi, int(settings.n_coarse)):
                try_lambda(variant, float(lam), "coarse")
        # the fine sweep around the best coarse candidate (and its derivative variant)
        best = choose(sweep, parsimony)
        step = (hi - lo) / (int(settings.n_coarse) - 1)
        for o in np.linspace(-step, step, int(settings.n_fine) + 2)[1:-1]:
            lam = best["lambda"] * 10.0**o
            if 0 < lam <= lambda_max and not np.isclose(o, 0.0):
                try_lambda(best["segment_ends"], float(lam), "fine")
    chosen = choose(sweep, parsimony)
    got = fitted[chosen["_key"]]
    if distinct is not None:
        distinct.extend(candidates(sweep, fitted))
    records = [{k: v for k, v in r.items() if k != "_key"} for r in sweep]
    return records, {k: v for k, v in chosen.items() if k != "_key"}, got


def candidates(
    sweep: list[dict[str, Any]], fitted: dict[tuple[str, bytes], dict[str, Any]]
) -> list[dict[str, Any]]:
    """One record per distinct support of a sweep (its largest λ), with coefficients."""
    out: dict[tuple[str, bytes], dict[str, Any]] = {}
    for r in sweep:
        k = r["_key"]
        if k not in out or r["lambda"] > out[k]["lambda"]:
            out[k] = {**{a: b for a, b in r.items() if a != "_key"}, **fitted[k]}
    return list(out.values())
