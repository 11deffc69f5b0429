"""The identified model's right-hand side ``dx/dt = Ξ θ(x, u)`` and its free run (Eq. 12).

:class:`FeatureRHS` evaluates the active library columns only (vectorised monomials; the
Jacobian by one batched forward difference), and :func:`free_run` integrates it by
:func:`nlsysid.simulate.integrate_zoh` (exact zero-order hold, LSODA) rather than by
pysindy's ``simulate``, which interpolates the input cubically, truncates silently and is
much slower (``python -m bench.bench_sindy``). A free run stops as ``"diverged"`` when a state
leaves the model's bound or is not finite, when the solver fails or stalls, after
``max_seconds`` of wall clock, or after a budget of right-hand-side evaluations, so a
divergent model stops in bounded time and, the budget being deterministic, the same seed
gives the same result. These checks run inside the right-hand side: a solver event costs
more than the right-hand side itself.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from nlsysid.identify.libraries import Monomials, key_term_values
from nlsysid.simulate import integrate_zoh

if TYPE_CHECKING:
    from nlsysid.plants.base import Plant

#: right-hand-side evaluations allowed per sample of a free run (plus a fixed allowance)
_EVALS_PER_SAMPLE = 10
_EVALS_FIXED = 2_000
#: right-hand-side calls over which a free run must gain 1e-3 sample times (else stalled)
_STALL_WINDOW = 200
#: pieces of a chunked free run, after each of which ``on_chunk`` may stop it
_N_CHUNKS = 8

#: ``on_chunk(a, b, x[a:b+1]) -> bool``: go on (True) or stop the free run
OnChunk = Callable[[int, int, NDArray], bool]


class _Stop(ArithmeticError):
    """A free run must stop: budget, bound or deadline (integrate_zoh reports "diverged")."""


class FeatureRHS:
    """``dx/dt = Ξ θ(x, u)`` on the active columns; picklable, vectorised.

    Parameters
    ----------
    monomials : Monomials
        The active columns over the base ``[x, u, k]``.
    coef : ndarray (n_x, n_active)
        Physical coefficients of those columns.
    plant : Plant or None
        For the key terms.
    key_terms : tuple
        Key terms in the base (empty for SINDYc).
    key_sizes : sequence of int
        Columns of each key term.
    fd_scale : ndarray (n_x,)
        Typical state magnitudes for the Jacobian's difference steps.

    Notes
    -----
    Only the key terms that an active column uses are evaluated; the single-point call
    (what the ODE solver makes) skips the 2-D bookkeeping. Inside
    :func:`integrate_zoh` floating-point warnings are already silenced.
    """

    def __init__(
        self,
        monomials: Monomials,
        coef: NDArray,
        plant: Plant | None,
        key_terms: Sequence[Any],
        key_sizes: Sequence[int],
        fd_scale: NDArray,
    ) -> None:
        self.coef = np.asarray(coef, dtype=float)
        self.plant = plant
        self.fd_scale = np.asarray(fd_scale, dtype=float)
        self.budget: int | None = None
        self.bound: NDArray | None = None
        self.deadline: float | None = None
        #: free runs the wall-clock cap stopped (the valve is off unless max_seconds is
        #: set; a run it stopped depends on the machine's load, so it is counted)
        self.n_clock_stops = 0
        self.n_evals = 0
        self.min_advance = 0.0
        self._window: tuple[int, float] = (0, -math.inf)
        n_xu = monomials.n_base - int(sum(key_sizes))
        used = {i for c in monomials.combos for i in c}
        # keep only the key terms some active column uses; renumber the base accordingly
        keep, remap, offset, pos = [], {}, n_xu, n_xu
        scalar = True  # every kept key term is one column (a point twin gives a float)
        for kt, m in zip(key_terms, key_sizes, strict=True):
            cols = range(offset, offset + int(m))
            if used & set(cols):
                keep.append(kt)
                scalar = scalar and int(m) == 1
                for c in cols:
                    remap[c] = pos
                    pos += 1
            offset += int(m)
        combos = [tuple(remap.get(i, i) for i in c) for c in monomials.combos]
        self.monomials = Monomials(combos, pos)
        self.key_terms = tuple(keep)
        # single-point twins of the key terms (all or none: the base's order is kept)
        points = [getattr(kt, "point", None) for kt in keep]
        use = keep and scalar and None not in points
        self._points = tuple(points) if use else None

    def many(self, x: NDArray, u: NDArray) -> NDArray:
        """Derivatives at many points: ``x (N, n_x)``, ``u (N, n_u)`` -> ``(N, n_x)``."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        u = np.atleast_2d(np.asarray(u, dtype=float))
        if u.shape[0] != x.shape[0]:
            u = np.broadcast_to(u, (x.shape[0], u.shape[1]))
        with np.errstate(all="ignore"):
            parts = [x, u]
            if self.key_terms:
                parts.append(key_term_values(self.plant, x, u, self.key_terms))
            theta = self.monomials(np.hstack(parts))
            return theta @ self.coef.T

    def arm(
        self,
        budget: int,
        bound: NDArray | None,
        max_seconds: float | None,
        min_advance: float = 0.0,
    ) -> None:
        """Set the stop rules of one free run: evaluation budget, state bound, deadline,
        and ``min_advance`` (time the solver must gain per ``_STALL_WINDOW`` calls)."""
        self.budget = int(budget)
        self.n_evals = 0
        self.min_advance = float(min_advance)
        self._window = (0, -math.inf)
        self.bound = None if bound is None else np.asarray(bound, dtype=float)
        self.deadline = (
            None if max_seconds is None else time.perf_counter() + float(max_seconds)
        )

    def _count(self) -> None:
        self.n_evals += 1
        if self.budget is not None and self.n_evals > self.budget:
            raise _Stop(f"right-hand-side evaluation budget ({self.budget}) exhausted")
        if self.deadline is not None and time.perf_counter() > self.deadline:
            self.n_clock_stops += 1
            raise _Stop("wall-clock cap reached")

    def _check_state(self, x: NDArray) -> None:
        if self.bound is not None and not (np.abs(x) <= self.bound).all():
            raise _Stop("state left the bound (100 training ranges) or is not finite")

    def _check_progress(self, t: float) -> None:
        # a solver crawling (e.g. into a singular line of a key term) gains no time
        k0, t0 = self._window
        if self.n_evals - k0 >= _STALL_WINDOW:
            if t - t0 < self.min_advance:
                raise _Stop(f"solver stalled near t={t:g}")
            self._window = (self.n_evals, t)
        elif t0 == -math.inf:
            self._window = (self.n_evals, t)

    def __call__(self, t: float, x: NDArray, u: NDArray) -> NDArray:
        self._count()
        self._check_state(x)
        self._check_progress(t)
        return self.coef @ self.features(x, u)

    def features(self, x: NDArray, u: NDArray) -> NDArray:
        """The active library columns ``θ(x, u)`` at one point ``(n_active,)``."""
        if self._points is not None:
            base = np.concatenate([x, u, [f(x, u, self.plant) for f in self._points]])
        elif self.key_terms:
            x2, u2 = x[None, :], u[None, :]
            ks = [np.ravel(kt.func(x2, u2, self.plant)) for kt in self.key_terms]
            base = np.concatenate([x, u, *ks])
        else:
            base = np.concatenate([x, u])
        return self.monomials.one(base)

    def jac(self, x: NDArray, u: NDArray) -> NDArray:
        """``df/dx`` by one batched forward difference (n_x + 1 points in one call)."""
        self._count()
        n = x.size
        h = 1.5e-8 * np.maximum(np.abs(x), self.fd_scale)
        pts = np.vstack([x, x[None, :] + np.diag(h)])
        f = self.many(pts, u[None, :])
        return ((f[1:] - f[0]) / h[:, None]).T.reshape(n, n)


def free_run(
    rhs: FeatureRHS,
    t: NDArray,
    u: NDArray,
    x0: NDArray,
    *,
    bound: NDArray,
    x_scale: NDArray,
    rtol: float,
    max_seconds: float | None,
    on_chunk: OnChunk | None = None,
) -> tuple[NDArray, str, str]:
    """Integrate ``rhs`` under zero-order hold from ``x0``; ``(x, status, message)``.

    Parameters
    ----------
    rhs : FeatureRHS
        The model; armed here with the run's stop rules (evaluation budget: 10 per sample
        plus 2000, a deterministic bound on the cost).
    t, u : ndarray
        The grid and the held inputs (time-first).
    x0 : ndarray (n_x,)
        Initial state.
    bound : ndarray (n_x,)
        A state beyond ``±bound`` stops the run as ``"diverged"``.
    x_scale : ndarray (n_x,)
        Typical state magnitudes: the absolute tolerance is ``1e-3 rtol x_scale``.
    rtol : float
        LSODA's relative tolerance.
    max_seconds : float or None
        Wall-clock cap (None: none).
    on_chunk : callable, optional
        ``on_chunk(a, b, x[a:b+1])``; with it the grid is integrated in ``_N_CHUNKS``
        pieces (exact: each piece restarts from the previous one's last state under the
        same held inputs), and a False return stops the run as ``"pruned"``.

    Returns
    -------
    x : ndarray (N, n_x)
        The states, NaN after a stop.
    status : {"ok", "diverged", "pruned"}
    message : str
        Why it stopped (empty when ``"ok"``).
    """
    dt_min = float(np.min(np.diff(t))) if t.size > 1 else 0.0
    rhs.arm(
        _EVALS_FIXED + _EVALS_PER_SAMPLE * t.size,
        bound,
        max_seconds,
        min_advance=1e-3 * dt_min,
    )
    x0 = np.asarray(x0, dtype=float)
    x = np.full((t.size, x0.size), np.nan)
    x[0] = x0
    if not np.all(np.abs(x0) <= bound):
        return x, "diverged", "initial state outside the model's bound"
    n_chunks = 1 if on_chunk is None else _N_CHUNKS
    cuts = np.unique(np.linspace(0, t.size - 1, n_chunks + 1).round().astype(int))
    for a, b in itertools.pairwise(cuts):
        xs, status, msg = integrate_zoh(
            rhs,
            t[a : b + 1],
            u[a : b + 1],
            x[a],
            jac=rhs.jac,
            method="LSODA",
            rtol=rtol,
            atol=1e-3 * rtol * x_scale,
        )
        x[a : b + 1] = xs
        if status != "ok" or not np.all(np.isfinite(xs)):
            return x, "diverged", msg or "non-finite state"
        if on_chunk is not None and not on_chunk(int(a), int(b), xs):
            return x, "pruned", "stopped: cannot beat the best candidate"
    return x, "ok", ""
