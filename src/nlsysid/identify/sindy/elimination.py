"""Backward elimination of a refined model's terms, predicted by its Gauss-Newton model.

Equation-error regression on noisy states keeps terms that only offset one another's bias
(near-collinear library columns); once the coefficients are refined on the output error
(:mod:`~nlsysid.identify.sindy.refine`), most of those terms are not needed. Which can go
is predicted from the refinement's last Jacobian ``J`` (residuals against parameters):
in the local model ``r(q) ≈ r* + J (q - q*)``, fixing a set ``S`` of parameters at
``c_S`` and re-optimising the rest raises the sum of squares by

.. math::

    Δ(S) = (c_S - q^*_S)^T \\left[(J^T J)^{-1}\\right]_{SS}^{-1} (c_S - q^*_S),

(a constrained least-squares step, the Wald statistic of ``S``). Terms are removed greedily,
each time the one whose removal raises ``Δ`` least, which gives an order and the predicted
sum of squares after each removal; the caller refines the reduced support and accepts it
only if its *actual* free-run error stays within the parsimony slack.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def elimination_order(
    jac: NDArray, q: NDArray, zero_at: NDArray, n_coef: int, max_sse: float
) -> tuple[list[int], list[float]]:
    """Greedy backward elimination of coefficients in the Gauss-Newton model.

    Parameters
    ----------
    jac : ndarray (n_residuals, n_params)
        Jacobian of the residuals at the refined parameters ``q``.
    q : ndarray (n_params,)
        The refined parameters; the first ``n_coef`` are coefficients, the rest (initial
        states) are never removed.
    zero_at : ndarray (n_coef,)
        The value of each coefficient parameter at which its term is zero.
    n_coef : int
        How many leading parameters may be removed.
    max_sse : float
        Stop once the predicted increase of the sum of squares exceeds this.

    Returns
    -------
    order : list of int
        Coefficient indices in the order of removal (while the prediction stays within
        ``max_sse``).
    delta : list of float
        The predicted increase of the sum of squares after removing ``order[:k + 1]``.
    """
    cov = _covariance(jac)
    gap = np.asarray(zero_at, float) - q[:n_coef]
    order: list[int] = []
    delta: list[float] = []
    left = list(range(n_coef))
    while left:
        best_j, best_d = -1, np.inf
        for j in left:
            s = [*order, j]
            e = gap[s]
            m = cov[np.ix_(s, s)]
            d = float(e @ np.linalg.lstsq(m, e, rcond=None)[0])
            if d < best_d:
                best_j, best_d = j, d
        if not best_d <= max_sse:
            break
        order.append(best_j)
        delta.append(max(best_d, 0.0))
        left.remove(best_j)
    return order, delta


def reduced_step(
    jac: NDArray, q: NDArray, zero_at: NDArray, removed: list[int]
) -> NDArray:
    """The Gauss-Newton model's step ``q - q*`` to its optimum with ``removed`` at zero.

    ``δ = C_{:S} C_{SS}^{-1} (c_S - q^*_S)`` with ``C = (J^T J)^{-1}``: the start of the
    reduced model's refinement (the removed terms' work moved onto the others).
    """
    cov = _covariance(jac)
    e = np.asarray(zero_at, float)[removed] - q[removed]
    w = np.linalg.lstsq(cov[np.ix_(removed, removed)], e, rcond=None)[0]
    return cov[:, removed] @ w


def _covariance(jac: NDArray) -> NDArray:
    """``(J^T J)^+``: the pseudo-inverse, since offsetting terms make it singular."""
    return np.linalg.pinv(jac.T @ jac, rcond=1e-12, hermitian=True)
