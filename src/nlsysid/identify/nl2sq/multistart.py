"""NL2SQ's multi-start: seeded start values around the plant's (or the guessed) values,
one solve from each, the lowest cost kept (ties: the earliest start)."""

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
    """Seeded start values, one row per start.

    ``theta0_j = c_j (1 + perturbation s_j)`` around the centre ``c`` (the guess where
    given, else the plant's value), ``s_j = +-1`` (``"sign"``) or ``U[-1, 1]``
    (``"uniform"``); the first start takes the guessed values unperturbed.
    """
    rng = np.random.default_rng(random_state)
    values = plant.params
    guess = dict(initial_guess or {})
    centre = np.array([float(guess.get(n, values[n])) for n in names])
    explicit = np.array([n in guess for n in names])
    # every draw is made up front, so start k does not depend on the fits before it
    shape = (int(n_starts), len(names))
    if perturbation_kind == "sign":
        s = rng.choice(np.array([-1.0, 1.0]), size=shape)
    else:
        s = rng.uniform(-1.0, 1.0, size=shape)
    out = []
    for k in range(shape[0]):
        th = centre * (1.0 + perturbation * s[k])
        if k == 0:
            th = np.where(explicit, centre, th)
        # a start outside the admissible range moves halfway back towards the centre
        th = np.where(th <= lower, 0.5 * (lower + centre), th)
        th = np.where(th >= upper, 0.5 * (upper + centre), th)
        out.append(th)
    return out


@dataclass
class MultistartResult:
    """The starts' table and the best start."""

    rows: list[dict[str, Any]]
    best_start: int
    cost: float
    result: OptimizeResult
    transform: Transform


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
    from ``x0`` in steps of ``x0_scale``."""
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
                "message": str(res.message),
            }
        )
        if best is None or res.cost < best[0]:
            best = (float(res.cost), k, res, tr)
    if best is None:  # unreachable: n_starts >= 1 is declared
        raise IdentificationError("nl2sq: no start was run")
    cost, k_best, res, tr = best
    return MultistartResult(rows, k_best, cost, res, tr)
