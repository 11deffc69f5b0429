"""Ensemble SINDy: bagged STLSQ fits give every library term an inclusion probability.

The ensemble of Fasel et al. (2022, "Ensemble-SINDy", Proc. R. Soc. A 478: 20210904), as
pysindy's ``EnsembleOptimizer`` builds it, on our scaled regression (paper Eq. 17):

* **Bagging.** ``n_models`` bootstrap replicates of the regression rows are drawn with
  replacement and each is fitted by STLSQ at the same λ
  (:func:`~nlsysid.identify.sindy.regression.scaled_problem` +
  :func:`~nlsysid.identify.sindy.regression.stlsq`; the RMS scaling is recomputed per
  bag, so a bag replicates the whole fit). Rows of one input segment are correlated
  (one smooth arc, one stencil or window per segment), so the bootstrap resamples
  **segments** (``groups``), a block bootstrap; with fewer than :data:`MIN_GROUPS`
  segments it resamples rows, as pysindy does.
* **Library bagging** (``drop_terms``): each bag also leaves out that many library
  columns at random, as ``EnsembleOptimizer(library_ensemble=True,
  n_candidates_to_drop=...)``.
* **Inclusion probability** of a term: the fraction of bags whose model keeps it. pysindy
  counts a left-out column as not kept; here it is the fraction of the bags in which the
  term was a candidate, so that ``drop_terms`` does not lower every probability by the
  same factor (without library bagging the two agree).
* **Aggregation.** The median over the bags (Fasel's "bragging", pysindy's default
  aggregator) and the mean ("bagging"), with the zeros of the bags that dropped the term,
  so a median is non-zero only for terms most bags keep. The interval is the percentile
  bootstrap interval between the quantiles ``quantiles`` of the same samples.

Rows are treated generically: derivative rows (``dx/dt`` on ``Θ(x, u)``) or integral and
weak-form rows (increments on integrals of ``Θ``) alike; arrays are time-first, in
physical units, not compressed. Coefficients are returned in physical units.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nlsysid.identify.sindy.regression import least_squares_on, scaled_problem, stlsq

#: fewer segments than this and the bootstrap resamples rows (a block bootstrap over a
#: handful of blocks has too few distinct replicates)
MIN_GROUPS = 5
#: characters MLflow accepts in a metric name on every OS (``mlflow.utils.validation``:
#: ``[/\w.\- :]``, without ``:`` on Windows); ``/`` separates our key's parts
_MLFLOW_UNSAFE = re.compile(r"[^A-Za-z0-9_.\- ]")
#: longest name part: keys stay far below MLflow's 250-character limit
_MAX_PART = 80


@dataclass(frozen=True, eq=False)
class Ensemble:
    """Bagged STLSQ fits of one regression at one λ (:func:`bag`).

    Attributes
    ----------
    inclusion : ndarray (n_targets, p)
        Inclusion probability in [0, 1] of every term in every equation: the fraction of
        the bags (those in which the term was a candidate) whose model keeps it.
    coef_median, coef_mean : ndarray (n_targets, p)
        Median and mean coefficient over those bags, zeros of the bags that thresholded
        the term included (physical units).
    coef_lo, coef_hi : ndarray (n_targets, p)
        The bootstrap percentile interval: the ``quantiles`` of the same samples.
    quantiles : tuple of float
        The interval's lower and upper quantile, e.g. ``(0.05, 0.95)``.
    coef_bags : ndarray (n_models, n_targets, p)
        Every bag's coefficients (physical units; NaN for the columns a bag left out).
    n_models : int
        Number of bags.
    lam : float
        The STLSQ threshold λ every bag used (scaled units when ``scaling``).
    resampled : {"groups", "rows"}
        What the bootstrap drew: whole groups (segments), or rows.
    n_groups : int
        Distinct groups in the data.
    """

    inclusion: NDArray
    coef_median: NDArray
    coef_mean: NDArray
    coef_lo: NDArray
    coef_hi: NDArray
    quantiles: tuple[float, float]
    coef_bags: NDArray
    n_models: int
    lam: float
    resampled: str
    n_groups: int

    def __post_init__(self) -> None:
        # frozen means the arrays too: a shared result is not edited in place
        for name in ("inclusion", "coef_median", "coef_mean", "coef_lo", "coef_hi"):
            getattr(self, name).setflags(write=False)
        self.coef_bags.setflags(write=False)


# ---------------------------------------------------------------------------- checks


def _as_rows(
    theta: ArrayLike, target: ArrayLike, groups: ArrayLike
) -> tuple[NDArray, NDArray, NDArray]:
    """``theta`` (n, p), ``target`` (n, m) and group labels (n,) as arrays, checked."""
    th = np.asarray(theta, dtype=float)
    tg = np.asarray(target, dtype=float)
    if tg.ndim == 1:
        tg = tg[:, None]
    if th.ndim != 2 or th.shape[0] < 1 or th.shape[1] < 1:
        raise ValueError(f"bag: theta must be 2-D (n_rows, p), got shape {th.shape}")
    if tg.ndim != 2 or tg.shape[0] != th.shape[0] or tg.shape[1] < 1:
        raise ValueError(
            f"bag: target must have theta's {th.shape[0]} rows (n_rows, n_targets), "
            f"got shape {tg.shape}"
        )
    gr = np.asarray(groups)
    if gr.shape != (th.shape[0],):
        raise ValueError(
            f"bag: groups must have shape ({th.shape[0]},) (one label per row), "
            f"got {gr.shape}"
        )
    if not np.issubdtype(gr.dtype, np.integer):
        raise ValueError(f"bag: groups must be integer labels, got dtype {gr.dtype}")
    for name, arr in (("theta", th), ("target", tg)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"bag: {name} has non-finite entries")
    return th, tg, gr


def _check_settings(
    lam: float,
    alpha: float,
    max_iter: int,
    n_models: int,
    rng: Any,
    fraction: float,
    quantiles: tuple[float, float],
    drop_terms: int,
    p: int,
) -> None:
    """One-line errors naming the argument, before any work."""

    def whole(v: Any) -> bool:
        return isinstance(v, int | np.integer) and not isinstance(v, bool)

    if not (whole(n_models) and n_models >= 1):
        raise ValueError(f"bag: n_models must be an integer >= 1, got {n_models!r}")
    if not (whole(max_iter) and max_iter >= 1):
        raise ValueError(f"bag: max_iter must be an integer >= 1, got {max_iter!r}")
    if not (whole(drop_terms) and 0 <= drop_terms < p):
        raise ValueError(
            f"bag: drop_terms must be an integer in [0, {p}) (p = {p} columns), "
            f"got {drop_terms!r}"
        )
    if not (math.isfinite(lam) and lam >= 0):
        raise ValueError(f"bag: lam must be finite and >= 0, got {lam!r}")
    if not (math.isfinite(alpha) and alpha >= 0):
        raise ValueError(f"bag: alpha must be finite and >= 0, got {alpha!r}")
    if not (0 < fraction <= 1):
        raise ValueError(f"bag: fraction must be in (0, 1], got {fraction!r}")
    lo, hi = quantiles
    if not 0 <= lo < hi <= 1:
        raise ValueError(
            f"bag: quantiles must be (lo, hi) with 0 <= lo < hi <= 1, got {quantiles!r}"
        )
    if not isinstance(rng, np.random.Generator):
        raise TypeError(
            f"bag: rng must be a numpy Generator (np.random.default_rng(seed)), "
            f"got {type(rng).__name__}"
        )


# ---------------------------------------------------------------------------- bagging


def _bootstrap_weights(
    rng: np.random.Generator, labels: NDArray, n_groups: int, fraction: float
) -> tuple[NDArray, NDArray, str]:
    """One bootstrap replicate as the rows it draws and their weights.

    A row drawn ``c`` times enters once with weight ``sqrt(c n_u / n_t)`` (``n_u`` rows
    drawn at least once, ``n_t`` draws in all): the RMS scales, the ``1/sqrt(n)`` of the
    compression and so the whole scaled problem are then those of the replicate with
    its duplicates, in exact arithmetic, on about 63 % of the rows.
    """
    if n_groups >= MIN_GROUPS:
        picks = rng.integers(0, n_groups, size=max(1, round(fraction * n_groups)))
        counts = np.bincount(picks, minlength=n_groups)[labels]
        how = "groups"
    else:
        n = labels.size
        picks = rng.integers(0, n, size=max(1, round(fraction * n)))
        counts = np.bincount(picks, minlength=n)
        how = "rows"
    rows = np.flatnonzero(counts)
    c = counts[rows].astype(float)
    return rows, np.sqrt(c * rows.size / c.sum()), how


def bag(
    theta: ArrayLike,
    target: ArrayLike,
    groups: ArrayLike,
    lam: float,
    *,
    scaling: bool,
    alpha: float,
    max_iter: int,
    n_models: int,
    rng: np.random.Generator,
    fraction: float = 1.0,
    quantiles: tuple[float, float] = (0.05, 0.95),
    drop_terms: int = 0,
) -> Ensemble:
    """Bootstrap the sparse regression of ``target`` on ``theta`` at a fixed λ.

    Each of the ``n_models`` bags draws ``round(fraction * n_groups)`` groups with
    replacement and keeps all their rows (a block bootstrap; rows of one input segment
    are correlated), or, with fewer than :data:`MIN_GROUPS` groups, draws
    ``round(fraction * n_rows)`` rows with replacement. It is solved as the single fit
    is: :func:`~nlsysid.identify.sindy.regression.scaled_problem` (RMS scaling from the
    bag's rows, QR compression) and STLSQ at ``lam``
    (:func:`~nlsysid.identify.sindy.regression.stlsq`, paper Eq. 17), then mapped back to
    physical units.

    Parameters
    ----------
    theta : array_like (n_rows, p)
        Library rows in physical units, uncompressed (``Θ(x, u)`` at derivative samples,
        or its integrals over windows for the integral/weak form).
    target : array_like (n_rows, n_targets) or (n_rows,)
        The regressed quantity per row (derivatives, or increments), physical units.
    groups : array_like of int (n_rows,)
        Each row's group (its input segment): the bootstrap's blocks.
    lam : float
        STLSQ threshold λ (scaled units when ``scaling``), the same for every bag.
    scaling : bool
        RMS scaling of columns and targets, as the estimator's ``scaling``.
    alpha, max_iter
        STLSQ's ridge weight and iterations, as the estimator's.
    n_models : int
        Number of bags (>= 1).
    rng : numpy.random.Generator
        The only source of randomness (one seed per run; nothing global is seeded).
    fraction : float, default 1.0
        Groups (or rows) drawn per bag relative to their number: 1.0 is the standard
        bootstrap (pysindy's ``n_subset = n_samples`` with ``replace=True``).
    quantiles : (float, float), default (0.05, 0.95)
        The interval's lower and upper quantile.
    drop_terms : int, default 0
        Library bagging: columns each bag leaves out at random (pysindy's
        ``n_candidates_to_drop``); 0 for plain bagging.

    Returns
    -------
    Ensemble
        Inclusion probabilities, median/mean coefficients and intervals, every bag's
        coefficients.

    Raises
    ------
    ValueError, TypeError
        A one-line message naming the bad argument (shapes, non-finite rows, settings).
    """
    th, tg, gr = _as_rows(theta, target, groups)
    p = th.shape[1]
    q = (float(quantiles[0]), float(quantiles[1]))
    _check_settings(
        float(lam), float(alpha), max_iter, n_models, rng, fraction, q, drop_terms, p
    )
    uniq, labels = np.unique(gr, return_inverse=True)
    coefs = np.full((int(n_models), tg.shape[1], p), np.nan)
    resampled = "rows"
    for k in range(int(n_models)):
        rows, w, resampled = _bootstrap_weights(rng, labels, uniq.size, fraction)
        cols = np.arange(p)
        if drop_terms:
            cols = np.sort(rng.choice(p, p - int(drop_terms), replace=False))
        w = w[:, None]
        prob = scaled_problem(th[np.ix_(rows, cols)] * w, tg[rows] * w, scaling)
        coef_s = stlsq(prob["a"], prob["b"], float(lam), alpha=alpha, max_iter=max_iter)
        coefs[k][:, cols] = coef_s * prob["ds"][:, None] / prob["cs"][None, :]
    return _aggregate(coefs, q, float(lam), resampled, uniq.size)


def _aggregate(
    coefs: NDArray, q: tuple[float, float], lam: float, resampled: str, n_groups: int
) -> Ensemble:
    """Inclusion, median, mean and interval over the bags where a term was a candidate."""
    cand = ~np.isnan(coefs)
    n_cand = cand.sum(axis=0)
    kept = np.sum(cand & (coefs != 0), axis=0)
    inclusion = np.divide(kept, n_cand, out=np.zeros(kept.shape), where=n_cand > 0)
    # a term no bag had as a candidate (possible with drop_terms) reads as absent
    filled = np.where(n_cand[None] > 0, coefs, 0.0)
    if cand.all():  # plain bagging: no NaN, the faster non-nan reductions
        stats = np.quantile(filled, [0.5, *q], axis=0)
        mean = filled.mean(axis=0)
    else:
        stats = np.nanquantile(filled, [0.5, *q], axis=0)
        mean = np.nanmean(filled, axis=0)
    return Ensemble(
        inclusion=inclusion,
        coef_median=stats[0],
        coef_mean=mean,
        coef_lo=stats[1],
        coef_hi=stats[2],
        quantiles=q,
        coef_bags=coefs,
        n_models=coefs.shape[0],
        lam=lam,
        resampled=resampled,
        n_groups=n_groups,
    )


# ---------------------------------------------------------------------------- use


def support(ens: Ensemble, min_inclusion: float = 0.5) -> NDArray:
    """The ensemble's support: terms kept by at least ``min_inclusion`` of the bags.

    Fasel et al.'s thresholding of inclusion probabilities; with the default 0.5 it is
    (up to ties at exactly half the bags) the support of the median model.

    Returns
    -------
    ndarray of bool (n_targets, p)
    """
    if not 0 < min_inclusion <= 1:
        raise ValueError(
            f"support: min_inclusion must be in (0, 1], got {min_inclusion!r}"
        )
    return ens.inclusion >= min_inclusion


def _check_names(
    ens: Ensemble, feature_names: list[str], target_names: list[str], who: str
) -> None:
    m, p = ens.inclusion.shape
    if len(feature_names) != p:
        raise ValueError(
            f"{who}: feature_names has {len(feature_names)} names for {p} library columns"
        )
    if len(target_names) != m:
        raise ValueError(
            f"{who}: target_names has {len(target_names)} names for {m} equations"
        )


def _pct(q: float) -> str:
    return f"{100 * q:g}"


def inclusion_table(
    ens: Ensemble,
    feature_names: list[str],
    target_names: list[str],
    *,
    min_inclusion: float = 0.5,
) -> str:
    """Every term with non-zero inclusion, as plain text (for ``summary()``).

    One line per (equation, term), equations in order and terms by decreasing inclusion:
    inclusion, median coefficient and the interval (physical units); ``*`` marks the
    terms of :func:`support` at ``min_inclusion``.
    """
    _check_names(ens, feature_names, target_names, "inclusion_table")
    chosen = support(ens, min_inclusion)
    lo, hi = _pct(ens.quantiles[0]), _pct(ens.quantiles[1])
    by = "groups" if ens.resampled == "groups" else "rows"
    lines = [
        f"{ens.n_models} bags over {by} ({ens.n_groups} groups), lambda = {ens.lam:.4g}; "
        f"interval: {lo} % to {hi} % quantiles; * inclusion >= {min_inclusion:g}",
        f"{'equation':<12} {'term':<24} {'incl':>5} {'median':>12} "
        f"{'[' + lo + ' %':>12} {hi + ' %]':>12}",
    ]
    for i, eq in enumerate(target_names):
        nz = np.flatnonzero(ens.inclusion[i] > 0)
        for j in nz[np.argsort(-ens.inclusion[i, nz], kind="stable")]:
            mark = " *" if chosen[i, j] else ""
            lines.append(
                f"{eq:<12} {feature_names[j]:<24} {ens.inclusion[i, j]:>5.2f} "
                f"{ens.coef_median[i, j]:>12.5g} {ens.coef_lo[i, j]:>12.5g} "
                f"{ens.coef_hi[i, j]:>12.5g}{mark}"
            )
    return "\n".join(lines)


def _key_parts(names: list[str]) -> list[str]:
    """Names as MLflow-safe key parts, still distinct (index suffix where they clash)."""
    out = []
    for name in names:
        s = _MLFLOW_UNSAFE.sub("_", name).strip() or "_"
        # "." or ".." as a path part is rejected by MLflow (the key would normalise away)
        out.append("_" if set(s) <= {"."} else s[:_MAX_PART])
    counts: dict[str, int] = {}
    for s in out:
        counts[s] = counts.get(s, 0) + 1
    return [f"{s}_{j}" if counts[s] > 1 else s for j, s in enumerate(out)]


def to_metrics(
    ens: Ensemble,
    feature_names: list[str],
    target_names: list[str],
    *,
    min_inclusion: float = 0.5,
    prefix: str = "ensemble",
) -> dict[str, float]:
    """The ensemble as flat MLflow metrics.

    Keys: ``<prefix>/n_models``, ``<prefix>/lambda``, ``<prefix>/n_support`` (terms at
    ``min_inclusion``), and per term with non-zero inclusion
    ``<prefix>/inclusion/<eq>/<term>``, ``<prefix>/coef_median/<eq>/<term>`` and the
    interval ``<prefix>/coef_q<lo>/<eq>/<term>``, ``<prefix>/coef_q<hi>/<eq>/<term>``
    (quantiles in percent, e.g. ``coef_q5``, ``coef_q95``); an absent term has inclusion
    0. Names keep the characters MLflow accepts on every OS (letters, digits, ``_ . -``
    and space); any other character becomes ``_`` (``"Ca exp(-E/RT)"`` →
    ``"Ca exp_-E_RT_"``), and names that then clash get their column index appended.
    """
    _check_names(ens, feature_names, target_names, "to_metrics")
    eqs, terms = _key_parts(target_names), _key_parts(feature_names)
    lo, hi = _pct(ens.quantiles[0]), _pct(ens.quantiles[1])
    out: dict[str, float] = {
        f"{prefix}/n_models": float(ens.n_models),
        f"{prefix}/lambda": float(ens.lam),
        f"{prefix}/n_support": float(np.sum(support(ens, min_inclusion))),
    }
    fields = (
        ("inclusion", ens.inclusion),
        ("coef_median", ens.coef_median),
        (f"coef_q{lo}", ens.coef_lo),
        (f"coef_q{hi}", ens.coef_hi),
    )
    for i, j in zip(*np.nonzero(ens.inclusion > 0), strict=True):
        for name, arr in fields:
            key = f"{prefix}/{name}/{eqs[i]}/{terms[j]}"
            out[key] = float(arr[i, j])
    return out


def ensemble_stage(
    est: Any,
    problems: dict[str, dict[str, Any]],
    chosen: dict[str, Any],
    got: dict[str, Any],
    distinct: list[dict[str, Any]],
    score: Callable[[NDArray, float], tuple[float, str]],
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Bagging at the chosen λ (:func:`~nlsysid.identify.sindy.ensemble.bag`):
    inclusion probabilities and intervals; with ``support="ensemble"`` the terms
    included in at least half the bags, least squares on them, are the model."""
    prob = problems[chosen["segment_ends"]]
    theta, target, groups = prob["rows"]
    est.ensemble_ = bag(
        theta,
        target,
        groups,
        chosen["lambda"],
        scaling=est.scaling,
        alpha=est.alpha_,
        max_iter=int(est.max_iter),
        n_models=int(est.n_ensemble),
        rng=np.random.default_rng(est.random_state),
    )
    if est.support != "ensemble":
        return chosen, got
    keep = support(est.ensemble_)
    coef_s = least_squares_on(prob["a"], prob["b"], keep)
    coef = coef_s * prob["ds"][:, None] / prob["cs"][None, :]
    err, status = score(coef, math.inf)
    record = {
        **chosen,
        "stage": "ensemble",
        "n_active": int(np.count_nonzero(coef_s)),
        "train_error": err,
        "status": status,
    }
    distinct.insert(0, {**record, "coef": coef, "coef_s": coef_s, "err": err})
    return record, {"coef": coef, "coef_s": coef_s}
