"""The stop rules of one NL2SQ integration: a count of right-hand-side evaluations, and an
optional wall-clock safety valve.

A trial parameter set far from the optimum can make the plant stiff or send it towards a
singular state, where the integrator crawls. The evaluation count bounds that work the
same way on every machine, so a fit stopped by it is the same fit on a loaded machine and
on an idle one. The wall clock (``max_seconds``, off by default) is a safety valve only:
a fit it stopped depends on the machine's load, so every firing is counted and the run is
tagged (:meth:`~nlsysid.identify.nl2sq.NL2SQ.run_tags`).
"""

from __future__ import annotations

import time
from collections.abc import Callable

from numpy.typing import NDArray

#: right-hand-side evaluations every integration may spend beyond its per-sample budget
EVALS_FIXED = 2_000


class BudgetStop(ArithmeticError):
    """An integration ran out of its budget (``integrate_zoh`` reports ``"diverged"``)."""


class IntegrationBudget:
    """Counts one integration's right-hand-side evaluations and stops it when spent.

    Parameters
    ----------
    evals_per_sample : int or None
        The integration may spend ``EVALS_FIXED + evals_per_sample * n_samples``
        evaluations (None: no count limit).
    max_seconds : float or None
        Wall-clock safety valve of the integration (None: none).

    Attributes
    ----------
    n_evals : int
        Evaluations of the integration armed last.
    stopped_by : {None, "count", "clock"}
        Which rule stopped it (None: neither).
    """

    def __init__(self, evals_per_sample: int | None, max_seconds: float | None) -> None:
        self.evals_per_sample = evals_per_sample
        self.max_seconds = max_seconds
        self.limit: int | None = None
        self.deadline: float | None = None
        self.n_evals = 0
        self.stopped_by: str | None = None

    def arm(self, n_samples: int) -> IntegrationBudget:
        """Start counting for an integration over ``n_samples`` samples."""
        self.n_evals = 0
        self.stopped_by = None
        eps = self.evals_per_sample
        self.limit = None if eps is None else EVALS_FIXED + int(eps) * int(n_samples)
        self.deadline = (
            None
            if self.max_seconds is None
            else time.perf_counter() + float(self.max_seconds)
        )
        return self

    def charge(self) -> None:
        """Count one evaluation; raise :class:`BudgetStop` once a rule is broken."""
        self.n_evals += 1
        if self.limit is not None and self.n_evals > self.limit:
            self.stopped_by = "count"
            raise BudgetStop(f"right-hand-side evaluation budget ({self.limit}) spent")
        # the clock is read only when the valve is on: it costs more than the count
        if self.deadline is not None and time.perf_counter() > self.deadline:
            self.stopped_by = "clock"
            raise BudgetStop(f"wall-clock safety valve ({self.max_seconds:g} s) fired")

    def wrap(
        self, f: Callable[[float, NDArray, NDArray], NDArray]
    ) -> Callable[[float, NDArray, NDArray], NDArray]:
        """``f`` charged once per call."""

        def counted(t: float, x: NDArray, u: NDArray) -> NDArray:
            self.charge()
            return f(t, x, u)

        return counted


class StopTally:
    """How many integrations of a fit each rule stopped."""

    def __init__(self) -> None:
        self.count = 0
        self.clock = 0

    def add(self, budget: IntegrationBudget) -> None:
        """Record the outcome of the integration ``budget`` watched."""
        if budget.stopped_by == "count":
            self.count += 1
        elif budget.stopped_by == "clock":
            self.clock += 1
