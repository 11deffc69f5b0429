"""NL2SQ's multi-start: distinct seeded start values around the plant's (or the guessed)
values, one solve from each, the lowest cost kept (ties: the earliest start), and which
starts ended in the same minimum.

Distances between starts are measured in the scaled space of the draw, ``z_j = (theta_j
- c_j) / (perturbation |c_j|)`` (``c`` the centre; ``|c_j|`` read as 1 where ``c_j =
0``): a sign start sits at a corner ``z = +-1`` of the unit cube, a uniform start inside
it. Two starts are distinct when they differ by at least :data:`MIN_SEPARATION` in some
``z_j`` (the largest difference, a Chebyshev distance).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import OptimizeResult

from nlsysid.identify.base import IdentificationError
from nlsysid.identify.nl2sq.parameters import Transform
from nlsysid.identify.nl2sq.residuals import _FitContext
from nlsysid.identify.nl2sq.solvers import solve

#: Smallest Chebyshev distance between two starts in the scaled space ``z`` (module
#: docstring): with the default 30 % perturbation, starts differ by at least 3 % of
#: the centre value in some parameter.
MIN_SEPARATION = 0.1
#: Candidate draws per requested start before giving up (a range too narrow for
#: ``n_starts`` distinct starts).
MAX_DRAWS_PER_START = 1000
#: Two end points are one minimum when their costs agree within this relative
#: tolerance (or :data:`MINIMUM_COST_ATOL` per residual) ...
MINIMUM_COST_RTOL = 1e-4
#: ... an absolute floor on the cost difference, per residual (scaled units): noise-free
#: fits end at costs set by the integrator's error, whose ratios mean nothing ...
MINIMUM_COST_ATOL = 1e-10
#: ... and their parameters within this relative distance (:func:`parameter_distance`).
MINIMUM_PARAM_RTOL = 1e-2


def start_values(
    plant: Any,
    names: tuple[str, ...],
    lower: NDArray,
    upper: NDArray,
    *,
    initial_guess: Mapping[str, float] | None,
    n_starts: int,
    perturbation: float,
    perturbation_kind: str,
    random_state: Any,
) -> list[NDArray]:
    """Distinct seeded start values, one row per start.

    ``theta0_j = c_j (1 + perturbation s_j)`` around the centre ``c`` (the guess where
    given, else the plant's value; ``|c_j|`` replaces ``c_j`` as the step's scale where
    ``c_j = 0``), ``s_j = +-1`` (``"sign"``) or ``U[-1, 1]`` (``"uniform"``); the first
    start takes the guessed values unperturbed. A start outside the admissible range
    moves halfway back from the bound crossed towards the centre.

    Every start is distinct from the earlier ones (:data:`MIN_SEPARATION` in the scaled
    space, module docstring): a candidate that is not is drawn again. ``"sign"`` draws
    the corners of the cube without replacement; once all ``2**p`` are tried (``p = 1``:
    after two starts) further starts are drawn as ``"uniform"``. The draws come one
    after another from ``numpy.random.default_rng(random_state)``, so a seed fixes the
    starts, the first start is the one a single-start fit uses, and more starts extend
    the list without changing the earlier ones.

    Raises
    ------
    IdentificationError
        When ``n_starts > 1`` and ``perturbation`` is 0, or the range leaves no room for
        ``n_starts`` distinct starts (no new one in ``MAX_DRAWS_PER_START * n_starts``
        candidates).
    """
    n_starts = int(n_starts)
    check_starts(n_starts, perturbation)
    rng = np.random.default_rng(random_state)
    values = plant.params
    guess = dict(initial_guess or {})
    centre = np.array([float(guess.get(n, values[n])) for n in names])
    explicit = np.array([n in guess for n in names])
    step = perturbation * np.where(centre != 0, np.abs(centre), 1.0)
    p = len(names)

    def place(s: NDArray) -> NDArray:
        # the product form, not centre + step * s: a single-start fit's start stays
        # the same to the last bit
        th = np.where(centre != 0, centre * (1.0 + perturbation * s), step * s)
        th = np.where(th <= lower, 0.5 * (lower + centre), th)
        return np.where(th >= upper, 0.5 * (upper + centre), th)

    # the first start is drawn exactly as a single-start fit draws it
    s0 = _draw(rng, perturbation_kind, p)
    tried = set() if explicit.any() else {tuple(s0)}
    out = [place(np.where(explicit, 0.0, s0))]
    if n_starts == 1:
        return out
    z = [(out[0] - centre) / step]
    n_corners = 2**p
    for _ in range(MAX_DRAWS_PER_START * n_starts):
        if len(out) == n_starts:
            break
        corners = perturbation_kind == "sign" and len(tried) < n_corners
        s = _draw(rng, "sign" if corners else "uniform", p)
        if corners:
            if tuple(s) in tried:
                continue
            tried.add(tuple(s))
        th = place(s)
        zk = (th - centre) / step
        if min(np.max(np.abs(zk - zj)) for zj in z) < MIN_SEPARATION:
            continue
        out.append(th)
        z.append(zk)
    if len(out) < n_starts:
        raise IdentificationError(
            f"nl2sq: found only {len(out)} distinct starts of n_starts={n_starts} "
            f"(starts differ by at least {MIN_SEPARATION} x perturbation in some "
            "parameter, inside its admissible range); lower n_starts or raise "
            "perturbation"
        )
    return out


def check_starts(n_starts: int, perturbation: float) -> None:
    """More than one start needs a perturbation to tell them apart."""
    if int(n_starts) > 1 and not perturbation > 0:
        raise IdentificationError(
            f"nl2sq: n_starts={int(n_starts)} needs perturbation > 0 (with perturbation "
            "0 every start is the centre)"
        )


def _draw(rng: np.random.Generator, kind: str, p: int) -> NDArray:
    """One candidate ``s``: signs ``+-1`` or ``U[-1, 1]``, ``p`` of them."""
    if kind == "sign":
        return rng.choice(np.array([-1.0, 1.0]), size=p)
    return rng.uniform(-1.0, 1.0, size=p)


@dataclass
class MultistartResult:
    """The starts' table, the best start and how many minima the starts ended in."""

    rows: list[dict[str, Any]]
    best_start: int
    cost: float
    result: OptimizeResult
    transform: Transform
    n_minima: int


def run_starts(
    ctx: _FitContext,
    starts: list[NDArray],
    lower: NDArray,
    upper: NDArray,
    *,
    x0: NDArray,
    x0_scale: NDArray | None,
    method: str,
    bounded: bool,
) -> MultistartResult:
    """One solve per start; ``x0_scale`` given: the initial state is estimated too,
    from ``x0`` in steps of ``x0_scale``. The rows carry each start's minimum
    (:func:`label_minima`)."""
    names = ctx.names
    rows: list[dict[str, Any]] = []
    best: tuple[float, int, Any, Transform] | None = None
    for k, theta0 in enumerate(starts):
        tr = Transform(
            theta0,
            lower,
            upper,
            None if x0_scale is None else x0.copy(),
            None if x0_scale is None else x0_scale.copy(),
        )
        ctx.start(tr, x0)
        res, nfev, njev = solve(ctx, method, bounded)
        theta = tr.theta(res.x)
        rows.append(
            {
                "start": k,
                "initial": dict(zip(names, map(float, theta0), strict=True)),
                "final": dict(zip(names, map(float, theta), strict=True)),
                "cost": float(res.cost),
                "nfev": nfev,
                "njev": njev,
                "status": int(res.status),
                # scipy's status 0: the evaluation budget ran out before a tolerance
                "converged": int(res.status) > 0,
                "message": str(res.message),
            }
        )
        if best is None or res.cost < best[0]:
            best = (float(res.cost), k, res, tr)
    if best is None:  # unreachable: n_starts >= 1 is declared
        raise IdentificationError("nl2sq: no start was run")
    cost, k_best, res, tr = best
    n_minima = label_minima(rows, k_best, int(res.fun.size))
    return MultistartResult(rows, k_best, cost, res, tr, n_minima)


def parameter_distance(a: Mapping[str, float], b: Mapping[str, float]) -> float:
    """Largest relative difference ``|a_j - b_j| / max(|a_j|, |b_j|)`` (absolute where
    both are 0) between two parameter sets with the same names."""
    d = 0.0
    for n, va in a.items():
        vb = b[n]
        scale = max(abs(va), abs(vb))
        d = max(d, abs(va - vb) / scale if scale > 0 else 0.0)
    return d


def same_minimum(a: Mapping[str, Any], b: Mapping[str, Any], n_residuals: int) -> bool:
    """Two starts' end points are one minimum: costs within :data:`MINIMUM_COST_RTOL`
    (relative) or :data:`MINIMUM_COST_ATOL` per residual, and final parameters within
    :data:`MINIMUM_PARAM_RTOL` (:func:`parameter_distance`)."""
    ca, cb = a["cost"], b["cost"]
    tol = MINIMUM_COST_RTOL * max(abs(ca), abs(cb)) + MINIMUM_COST_ATOL * n_residuals
    if not abs(ca - cb) <= tol:  # a non-finite cost is never the same
        return False
    return parameter_distance(a["final"], b["final"]) <= MINIMUM_PARAM_RTOL


def label_minima(rows: list[dict[str, Any]], best_start: int, n_residuals: int) -> int:
    """Group the starts' end points into minima; returns how many.

    The starts are taken in order of cost (the best first); each joins the first
    minimum whose lowest-cost start it matches (:func:`same_minimum`), else opens a new
    one. Each row gains ``"minimum"`` (0: the best start's), ``"distance"`` (its
    :func:`parameter_distance` from the best start's final parameters) and
    ``"cost_ratio"`` (its cost over the best cost; ``inf`` where that is 0 and its own
    is not).
    """
    best = rows[best_start]
    order = sorted(range(len(rows)), key=lambda k: (rows[k]["cost"], k != best_start))
    heads: list[int] = []
    for k in order:
        row = rows[k]
        label = next(
            (i for i, h in enumerate(heads) if same_minimum(rows[h], row, n_residuals)),
            None,
        )
        if label is None:
            heads.append(k)
            label = len(heads) - 1
        row["minimum"] = label
        row["distance"] = parameter_distance(row["final"], best["final"])
        c, c0 = row["cost"], best["cost"]
        row["cost_ratio"] = c / c0 if c0 > 0 else (1.0 if c == c0 else float("inf"))
    return len(heads)


def minima_note(rows: list[dict[str, Any]], best_start: int) -> str:
    """A plain statement of where the starts ended (rows labelled by
    :func:`label_minima`)."""
    n = len(rows)
    if n == 1:
        return "one start: no other minima were looked for"
    n_min = 1 + max(r["minimum"] for r in rows)
    stopped = [r["start"] for r in rows if not r["converged"]]
    budget = (
        f"; start(s) {_list(stopped)} stopped at the evaluation budget (max_nfev) "
        "before converging, so their end points need not be minima"
        if stopped
        else ""
    )
    if n_min == 1:
        return (
            f"all {n} starts ended in the same minimum (costs within "
            f"{MINIMUM_COST_RTOL:g} relative or {MINIMUM_COST_ATOL:g} per residual, "
            f"parameters within {MINIMUM_PARAM_RTOL:g} relative){budget}"
        )
    groups = []
    for m in range(n_min):
        members = [r for r in rows if r["minimum"] == m]
        cost = min(r["cost"] for r in members)
        groups.append(
            f"start(s) {_list([r['start'] for r in members])} at cost {cost:.6g}"
        )
    return (
        f"the {n} starts ended in {n_min} different minima (costs differ by more "
        f"than {MINIMUM_COST_RTOL:g} relative or parameters by more than "
        f"{MINIMUM_PARAM_RTOL:g} relative): {'; '.join(groups)}. The fit keeps the "
        f"lowest cost (start {best_start}); other starts may find a lower one{budget}"
    )


def _list(ks: list[int]) -> str:
    return ", ".join(str(k) for k in ks)
