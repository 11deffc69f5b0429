"""Choosing a NARX model's structure on a validation block (shared by ARX and N3ARX).

Candidates are the lag pairs of :func:`lag_candidates`, and for N3ARX each crossed with the
hidden widths, indexed lag-major and width-minor. :func:`search` scores them, every one
(``"grid"``) or lags first and widths second (``"coordinate"``), by the free-run RMSE at
the validation samples (:func:`validation_rmse`); the lowest score wins.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from nlsysid.identify.base import IdentificationError


def lag_candidates(
    na: int | None, nb: int | None, lag_grid: tuple[int, ...] | list[int]
) -> list[tuple[int, int]]:
    """The ``(na, nb)`` pairs to try: fixed values as given; with both free, ``na = nb``
    over ``lag_grid`` (the documented small grid); with one free, the grid for it."""
    grid = [int(v) for v in lag_grid]
    if not grid and (na is None or nb is None):
        raise IdentificationError("lag_grid is empty and na/nb are not both given")
    if na is not None and nb is not None:
        return [(int(na), int(nb))]
    if na is None and nb is None:
        return [(g, g) for g in grid]
    return list(
        itertools.product(
            [na] if na is not None else grid, [nb] if nb is not None else grid
        )
    )


def check_lag_grid(model: Any) -> None:
    """The rule tying ``lag_grid`` to ``na`` and ``nb``: a free lag needs a grid."""
    if not list(model.lag_grid) and (model.na is None or model.nb is None):
        raise IdentificationError(
            f"{model.name}: lag_grid is empty and na/nb are not both given"
        )


def check_can_choose(
    name: str, n_candidates: int, val_fraction: float, what: str, fixed: str
) -> None:
    """Raise if there is more than one candidate but no validation block to choose by."""
    if n_candidates > 1 and val_fraction <= 0:
        raise IdentificationError(
            f"{name}: choosing {what} needs a validation split (val_fraction > 0) or "
            f"fixed {fixed}"
        )


def search(
    n_lags: int, n_widths: int, how: str, evaluate: Callable[[int], float]
) -> dict[int, float]:
    """Scores (lower is better) of the candidates visited, in the order visited.

    ``evaluate(i)`` trains and scores candidate ``i = lag * n_widths + width``, once.
    ``how="coordinate"`` (with both dimensions free) scores every lag at the middle
    width, then the other widths at the best lags (``n_lags + n_widths - 1`` points,
    not the product); otherwise every candidate is scored.
    """
    scores: dict[int, float] = {}

    def visit(indices: Iterable[int]) -> None:
        for i in indices:
            if i not in scores:
                scores[i] = evaluate(i)

    if how == "grid" or n_widths == 1 or n_lags == 1:
        visit(range(n_lags * n_widths))
    else:
        mid = n_widths // 2
        visit(k * n_widths + mid for k in range(n_lags))
        k_best = best(scores) // n_widths
        visit(k_best * n_widths + j for j in range(n_widths))
    return scores


def best(scores: dict[int, float], tiebreak: Callable[[int], Any] | None = None) -> int:
    """The candidate with the lowest score; among equals the lowest ``tiebreak`` (by
    default the first candidate: the smaller model)."""
    tie = (lambda i: i) if tiebreak is None else tiebreak
    return min(scores, key=lambda i: (scores[i], tie(i)))


def validation_rmse(
    run: Callable[[NDArray, NDArray], tuple[NDArray, int | None]],
    ys: NDArray,
    us: NDArray,
    val: NDArray,
    end: int,
    n_warmup: int,
) -> tuple[NDArray | None, int | None]:
    """Free-run RMSE per output channel at the validation samples (standardised units).

    The run ``run(ys[:end], us[:end])`` starts at the record's first sample, as the test
    free run does, and stops at ``end`` (one past the last training sample). Returns
    ``(rmse, None)``, ``(None, k)`` when the run left its bound at sample ``k``, or
    ``(None, None)`` when no validation sample lies after the warm-up.
    """
    score = val[:end].copy()
    score[:n_warmup] = False
    if not score.any():
        return None, None
    yf, k_fail = run(ys[:end], us[:end])
    if k_fail is not None:
        return None, k_fail
    e = yf[score] - ys[:end][score]
    return np.sqrt(np.mean(e**2, axis=0)), None
