"""Stability of a chosen model from other initial states of the training record.

The sweep and the refinement score a candidate by one free run, from the record's first
state. A model can follow that run closely and still diverge from another initial state
(spurious terms that only the first run's region keeps in check), which is how a test
record, started elsewhere, sees it. The check below needs no test data: the model's free
run must stay bounded from states the training record itself offers,

- the measured states at input switches spread over the record (each run goes on to the
  record's end, under the record's own inputs), and
- states drawn uniformly in the training record's box (the plant's states are physical
  there; a model that blows up from them has left the plant's dynamics),

half of the starts each. A run that fails (diverged, or out of the free run's bound) fails
the model. The empty model is stable without a run.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from nlsysid.identify.sindy.selection import SelectionWindow
from nlsysid.simulate import switch_segments

#: the tolerance of the checks' free runs (that of the sweep's scoring)
_CHECK_RTOL = 1e-6
#: shortest run of a check [samples]: a start later than this before the end is not used
_MIN_RUN = 20


def check_starts(
    window: SelectionWindow, n_starts: int, seed: int
) -> list[tuple[int, NDArray]]:
    """The checks' starts: ``(sample index in the window, initial state)`` pairs.

    ``n_starts // 2`` (at least 1) measured states at input switches spread evenly over the
    window's training samples (not its first, which the score already runs from), the
    rest drawn uniformly in the box of the training states (``seed``), each run from the
    window's start.
    """
    tr = np.flatnonzero(window.mask)
    x_tr = window.x[tr]
    lo, hi = x_tr.min(axis=0), x_tr.max(axis=0)
    switches = [
        a
        for a, _ in switch_segments(window.u)
        if 0 < a < window.t.size - _MIN_RUN and window.mask[a]
    ]
    n_shift = max(1, n_starts // 2) if switches else 0
    picks = [
        switches[(len(switches) * (j + 1)) // (n_shift + 1)] for j in range(n_shift)
    ]
    rng = np.random.default_rng(seed)
    boxed = [lo + (hi - lo) * rng.random(lo.size) for _ in range(n_starts - n_shift)]
    return [(k, window.x[k].copy()) for k in sorted(set(picks))] + [
        (0, x0) for x0 in boxed
    ]


def is_stable(
    est: Any,
    coef: NDArray,
    window: SelectionWindow,
    starts: list[tuple[int, NDArray]],
) -> bool:
    """Whether ``coef``'s free run stays bounded from every start (``est._integrate``,
    the model's bound and step budget)."""
    if not np.any(coef != 0):
        return True
    for k, x0 in starts:
        _, status, _ = est._integrate(
            coef, window.t[k:], window.u[k:], x0, max(float(est.rtol), _CHECK_RTOL)
        )
        if status != "ok":
            return False
    return True


def seed_of(random_state: Any) -> int:
    """An integer seed for the boxed starts (0 when ``random_state`` is not one)."""
    if isinstance(random_state, (int, np.integer)) and not isinstance(
        random_state, bool
    ):
        return int(random_state)
    return 0
