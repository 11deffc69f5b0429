"""Compiled fixed-step RK4 of the Cascaded Tanks model, many parameter sets at once.

:meth:`~nlsysid.plants.cascaded_tanks.CascadedTanks.simulate_rk4` runs every column of a
finite-difference Jacobian (one parameter set each) through the same zero-order-hold RK4;
in NumPy each of its ``4 n_sub`` stages per sample costs a few dozen array calls whatever
the number of columns, which makes a pre-fit minutes long. Here the same arithmetic is a
scalar loop compiled by numba (``cache=True``; ``NUMBA_DISABLE_JIT=1`` runs it as Python).

The right-hand side is :func:`~nlsysid.plants.cascaded_tanks.batch_rhs` plus an optional
additive correction ``c . phi(x, u)`` of the lower tank's balance, with ``phi`` the fixed
library :data:`CORRECTION_TERMS` (the hybrid grey box of the Cascaded Tanks study; all
zero: the physical model).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

#: the columns of the kernel's parameter matrix, in order
PARAM_ORDER = (
    "k1",
    "k2",
    "k3",
    "k4",
    "k5",
    "x1_max",
    "x2_max",
    "h0",
    "u0",
    "overflow_rate",
    "overflow_width",
    "a1",
    "a3",
)
#: the correction library of the lower tank's balance (levels in V, pump voltage in V)
CORRECTION_TERMS = ("1", "u", "x1", "x2", "x1^2", "x2^2", "x1*x2")
#: the square-root continuation's switch level (:data:`cascaded_tanks.DELTA`)
_DELTA = 1e-3


@njit(cache=True)
def _pow(h: float, a: float) -> float:
    # spow: h^a above DELTA, the chord h DELTA^(a-1) below
    if h < _DELTA:
        return h * _DELTA ** (a - 1.0)
    return h**a


@njit(cache=True)
def _softplus(z: float) -> float:
    return max(z, 0.0) + math.log1p(math.exp(-abs(z)))


@njit(cache=True)
def _rhs(
    x1: float, x2: float, u: float, p: NDArray, c: NDArray, overflow: bool
) -> tuple[float, float]:
    r1 = _pow(x1, p[11])
    r2 = _pow(x2 + p[7], p[12])
    q1 = q2 = 0.0
    if overflow:
        w, rate = p[10], p[9]
        q1 = rate * w * _softplus((x1 - p[5]) / w)
        q2 = rate * w * _softplus((x2 - p[6]) / w)
    d1 = -p[0] * r1 + p[3] * (u - p[8]) - q1
    d2 = p[1] * r1 - p[2] * r2 + p[4] * q1 - q2
    d2 += c[0] + c[1] * u + c[2] * x1 + c[3] * x2
    d2 += c[4] * x1 * x1 + c[5] * x2 * x2 + c[6] * x1 * x2
    return d1, d2


@njit(cache=True)
def rk4_kernel(
    u: NDArray,
    x0: NDArray,
    par: NDArray,
    corr: NDArray,
    dt: float,
    n_sub: int,
    overflow: bool,
) -> NDArray:
    """States (N, P, 2) on the sample grid of the columns' parameters ``par`` (P, 13),
    corrections ``corr`` (P, 7) and initial states ``x0`` (P, 2); ``u`` (N,) held."""
    n, n_cols = u.size, par.shape[0]
    out = np.empty((n, n_cols, 2))
    h = dt / n_sub
    for j in range(n_cols):
        p, c = par[j], corr[j]
        x1, x2 = x0[j, 0], x0[j, 1]
        for k in range(n):
            out[k, j, 0] = x1
            out[k, j, 1] = x2
            uk = u[k]
            for _ in range(n_sub):
                a1, a2 = _rhs(x1, x2, uk, p, c, overflow)
                b1, b2 = _rhs(x1 + 0.5 * h * a1, x2 + 0.5 * h * a2, uk, p, c, overflow)
                c1, c2 = _rhs(x1 + 0.5 * h * b1, x2 + 0.5 * h * b2, uk, p, c, overflow)
                d1, d2 = _rhs(x1 + h * c1, x2 + h * c2, uk, p, c, overflow)
                x1 = x1 + h / 6.0 * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
                x2 = x2 + h / 6.0 * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
    return out
