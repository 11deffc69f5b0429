"""Compiled per-sample loops of the NARX free runs (numba).

A free run is sequential: ``y(t)`` needs ``y(t-1)``. In numpy each sample costs a handful
of small-array calls, and the validation free runs of early stopping run the whole
training record after every epoch or Levenberg-Marquardt step. These kernels run the same
arithmetic, in the same order, as scalar loops compiled by numba (``cache=True``: compiled
once per install, then loaded from numba's on-disk cache). ``NUMBA_DISABLE_JIT=1`` runs them as
plain Python (slow, for debugging).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray


@njit(cache=True, nogil=True, inline="always")
def _push_sample(y: NDArray, t: int, hist: NDArray, v: NDArray) -> None:
    """Accept ``v`` as ``y(t)``: write it and shift it into the front of ``hist``."""
    # inline="always": a call per sample costs about as much as the ARX arithmetic
    ny, nh = v.shape[0], hist.shape[0]
    for i in range(nh - 1, ny - 1, -1):
        hist[i] = hist[i - ny]
    for k in range(ny):
        hist[k] = v[k]
        y[t, k] = v[k]


@njit(cache=True, nogil=True)
def mlp_free_run_kernel(
    y: NDArray,
    n_warm: int,
    hist: NDArray,
    hidden_drive: NDArray,
    out_drive: NDArray,
    w1y: NDArray,
    w2: NDArray,
    ly: NDArray,
    increment: bool,
    lo: NDArray,
    hi: NDArray,
) -> int:
    """Fill ``y[n_warm:]`` with the free run of the one-hidden-layer ReLU network.

    Per sample, with ``hist = [y(t-1); ...; y(t-na)]`` (``na n_y`` values, most recent
    first): ``h = relu(W1y hist + hidden_drive[t])``, ``y(t) = (W2 h + out_drive[t]) +
    Ly hist (+ y(t-1) in increment form)``. Stops at the first sample with a component
    outside ``(lo, hi)`` or non-finite and returns its index (that row of ``y`` is not
    written), else -1. ``hist`` is updated in place.

    Parameters
    ----------
    y : ndarray (N, n_y)
        Output; rows ``< n_warm`` are left as they are (the measured warm-up).
    n_warm : int
        First sample to compute.
    hist : ndarray (na n_y,)
        Lagged outputs at ``t = n_warm``, most recent first.
    hidden_drive, out_drive : ndarray (N, width), (N, n_y)
        The input-only parts of the hidden pre-activation and of the output.
    w1y, w2, ly : ndarray (width, na n_y), (n_y, width), (n_y, na n_y)
        The weights acting on the lagged outputs and on the hidden layer.
    increment : bool
        Add ``y(t-1)``.
    lo, hi : ndarray (n_y,)
        Open bounds; leaving them ends the run.
    """
    n, width = hidden_drive.shape
    ny = y.shape[1]
    nh = hist.shape[0]
    h = np.empty(width)
    v = np.empty(ny)
    for t in range(n_warm, n):
        for j in range(width):
            s = 0.0
            for i in range(nh):
                s += w1y[j, i] * hist[i]
            s += hidden_drive[t, j]
            h[j] = s if s > 0.0 else 0.0
        ok = True
        for k in range(ny):
            s = 0.0
            for j in range(width):
                s += w2[k, j] * h[j]
            s += out_drive[t, k]
            a = 0.0
            for i in range(nh):
                a += ly[k, i] * hist[i]
            s += a
            if increment:
                s += hist[k]
            v[k] = s
            if not (lo[k] < s < hi[k]):  # also catches NaN
                ok = False
        if not ok:
            return t
        _push_sample(y, t, hist, v)
    return -1


@njit(cache=True, nogil=True)
def sensitivity_recursion_kernel(sens: NDArray, m4: NDArray, n_warm: int) -> None:
    """Accumulate ``S(t) += sum_i M_i(t) S(t-i)`` in place, for ``t >= n_warm``.

    Parameters
    ----------
    sens : ndarray (N, n_y, P)
        On entry the direct parts ``D(t)`` (zero on the warm-up); on return the free-run
        sensitivities ``S(t)``.
    m4 : ndarray (N, n_y, na, n_y)
        ``M_i(t)`` as ``m4[t, :, i - 1, :]``.
    n_warm : int
        First sample of the recursion (``>= na``).
    """
    n, ny, n_p = sens.shape
    na = m4.shape[2]
    for t in range(n_warm, n):
        for i in range(1, na + 1):
            for k in range(ny):
                for j in range(ny):
                    c = m4[t, k, i - 1, j]
                    for q in range(n_p):
                        sens[t, k, q] += c * sens[t - i, j, q]


@njit(cache=True, nogil=True)
def linear_free_run_kernel(
    y: NDArray, n_warm: int, hist: NDArray, drive: NDArray, a: NDArray,
    lo: NDArray, hi: NDArray,
) -> int:  # fmt: skip
    """Fill ``y[n_warm:]`` with the ARX free run ``y(t) = drive(t) + a hist``.

    ``hist = [y(t-1); ...; y(t-na)]`` (``na n_y`` values, most recent first, updated in
    place); each output sums ``drive(t, k)`` and then ``a[k, i] hist[i]`` in order of
    ``i``. Stops at the first sample with a component outside ``(lo, hi)`` or non-finite
    and returns its index (that row of ``y`` is not written), else -1.

    Parameters
    ----------
    y : ndarray (N, n_y)
        Output; rows ``< n_warm`` are left as they are (the measured warm-up).
    n_warm : int
        First sample to compute.
    hist : ndarray (na n_y,)
        Lagged outputs at ``t = n_warm``, most recent first.
    drive : ndarray (N, n_y)
        The input and constant part of each output.
    a : ndarray (n_y, na n_y)
        The coefficients of the lagged outputs.
    lo, hi : ndarray (n_y,)
        Open bounds; leaving them ends the run.
    """
    n, ny = drive.shape
    nh = hist.shape[0]
    v = np.empty(ny)
    for t in range(n_warm, n):
        ok = True
        for k in range(ny):
            s = drive[t, k]
            for i in range(nh):
                s += a[k, i] * hist[i]
            v[k] = s
            if not (lo[k] < s < hi[k]):  # also catches NaN
                ok = False
        if not ok:
            return t
        _push_sample(y, t, hist, v)
    return -1


def warm_up() -> None:
    """Compile the loops now, or load them from numba's cache.

    The first call in a process costs that once (a fraction of a second from the cache,
    more to compile after an install; ``python -m bench.peers_narx`` prints what it took); a
    benchmark calls this before its clocks so that its first timed fit does not pay it.
    """
    y = np.zeros((3, 1))
    mlp_free_run_kernel(
        y, 1, np.zeros(1), np.zeros((3, 1)), np.zeros((3, 1)), np.zeros((1, 1)),
        np.zeros((1, 1)), np.zeros((1, 1)), True, np.full(1, -1.0), np.full(1, 1.0),
    )  # fmt: skip
    sensitivity_recursion_kernel(np.zeros((3, 1, 1)), np.zeros((3, 1, 1, 1)), 1)
    linear_free_run_kernel(
        y, 1, np.zeros(1), np.zeros((3, 1)), np.zeros((1, 1)), np.full(1, -1.0),
        np.full(1, 1.0),
    )  # fmt: skip
