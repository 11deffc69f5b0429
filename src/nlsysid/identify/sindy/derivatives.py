"""Step 1 of the kSINDYc/SINDYc fit: time derivatives per input segment (paper Eq. 11).

Under zero-order hold the state is smooth between input switches and its derivative jumps
at a switch, so a stencil across a switch is wrong by O(1). The record is cut into the
intervals on which ``u`` is constant (:func:`nlsysid.simulate.switch_segments`); on each,
pysindy's ``FiniteDifference(order=fd_order)`` (its non-uniform formula) runs on the
*training* samples of the interval plus the first sample after it (``x`` is continuous
there, so it closes the same smooth arc). Test samples are never read; the paper
protocol's random 70 % makes the sub-grid non-uniform, which pysindy's stencils handle.
Plain finite differences because the records are noise-free, where smoothing only biases;
``"smoothed_fd"`` (pysindy's ``SmoothedFiniteDifference``, Savitzky-Golay, its window
chosen from the data by the estimator, :func:`~nlsysid.identify.sindy.smoothing.choose_window`)
is for noisy data and returns the smoothed states too, as pysindy does
(Savitzky-Golay assumes a uniform grid: on the random sub-grid it is an approximation).
"""

from __future__ import annotations

import numpy as np
import pysindy as ps
from numpy.typing import NDArray

from nlsysid.simulate import switch_segments

#: the values of the estimators' ``differentiation``
DIFFERENTIATIONS = ("auto", "fd", "smoothed_fd", "weak")


def _differentiator(
    kind: str, fd_order: int, n: int, window: int = 11
) -> ps.BaseDifferentiation | None:
    if kind == "fd":
        return ps.FiniteDifference(order=fd_order)
    window = min(int(window), n if n % 2 else n - 1)
    if window <= 3:
        return None
    return ps.SmoothedFiniteDifference(
        smoother_kws={"window_length": window, "polyorder": 3, "axis": 0},
        order=fd_order,
    )


def zoh_derivatives(
    t: NDArray,
    x: NDArray,
    u: NDArray,
    mask: NDArray,
    *,
    kind: str = "fd",
    fd_order: int = 6,
    window: int = 11,
) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Time derivatives at the training samples, one input segment at a time.

    Parameters
    ----------
    t, x, u : ndarray
        The record (time-first).
    mask : ndarray of bool (N,)
        Training samples; only these are read.
    kind : {"fd", "smoothed_fd"}
        pysindy ``FiniteDifference`` or ``SmoothedFiniteDifference``.
    fd_order : int
        Accuracy order of the stencils.
    window : int
        Savitzky-Golay window of ``smoothed_fd`` (capped by the segment's length).

    Returns
    -------
    idx : ndarray of int
        Training samples that got a derivative (segments with fewer training samples than
        a stencil are skipped).
    x_used : ndarray (len(idx), n_x)
        States at those samples (smoothed for ``smoothed_fd``).
    x_dot : ndarray (len(idx), n_x)
    edge : ndarray of bool (len(idx),)
        Rows only one-sided stencils reach (the rows pysindy's ``drop_endpoints=True``
        would drop, per segment): right after a switch the derivative has just jumped and
        the transient is fastest, and one-sided stencils are least accurate there.
    """
    n = t.size
    need = fd_order + 1
    n_stencil = 2 * ((1 + 1) // 2) - 1 + fd_order  # pysindy's stencil size for d = 1
    left = (n_stencil - 1) // 2
    right = left if fd_order % 2 == 0 else left + 1
    idx_all, xs, xds, edges = [], [], [], []
    for a, b in switch_segments(u):
        seg = np.arange(
            a, min(b + 1, n)
        )  # the next segment's first sample ends this arc
        seg = seg[mask[seg]]
        if seg.size < need or not (seg < b).any():
            continue
        diff = _differentiator(kind, fd_order, seg.size, window)
        if diff is None:
            continue
        xd = np.asarray(diff(x[seg], t[seg]))
        xsm = np.asarray(getattr(diff, "smoothed_x_", x[seg]))
        pos = np.arange(seg.size)
        edge = (pos < left) | (pos >= seg.size - right)
        keep = (seg < b) & np.all(np.isfinite(xd), axis=1)
        idx_all.append(seg[keep])
        xs.append(xsm[keep])
        xds.append(xd[keep])
        edges.append(edge[keep])
    if not idx_all:
        e = np.empty((0, x.shape[1]))
        return np.empty(0, int), e, e.copy(), np.empty(0, bool)
    return (
        np.concatenate(idx_all),
        np.vstack(xs),
        np.vstack(xds),
        np.concatenate(edges),
    )
