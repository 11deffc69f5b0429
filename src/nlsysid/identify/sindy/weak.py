"""Step 1, derivative-free: the weak (integral) form of ``dx/dt = Ξ θ(x, u)``.

Inside an input segment the held input is constant and the state smooth, so for a test
function ``φ`` supported on a window ``[t_l, t_r]`` of the segment (Messenger & Bortz 2021,
weak SINDy), integration by parts gives

.. math::

    -\\int φ'(t)\\, x(t)\\, dt = \\int φ(t)\\, θ(x(t), u)\\, dt \\; Ξ^T ,

with no derivative of the data: the noise on ``x`` is averaged by ``φ'`` on the left and by
``φ`` on the right. ``φ(t) = ((t - t_l)(t_r - t))^p``, normalised to unit integral (a row is
then a weighted mean of ``dx/dt`` over the window, in the units of a derivative row), with
``p = 4``: ``φ`` and its first derivatives vanish at both ends, so the trapezoid rule on the
samples is accurate to high order on clean data and needs no sample outside the segment.
Windows of ``width`` samples overlap by half; a segment shorter than a window gets one
window over the whole segment, and one shorter than :data:`MIN_NODES` samples none.
Only training samples are nodes (the paper protocol's random sub-grid is a non-uniform
grid for the trapezoid rule).

The rows are linear in the library's values at the nodes, so the estimator builds
``A = V Θ(x_nodes, u_seg)`` and ``B = D x_nodes`` from :class:`WeakRows` and regresses as for
derivative rows (:mod:`~nlsysid.identify.sindy.regression`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from nlsysid.simulate import switch_segments

#: the test function's exponent
_P = 4
#: fewest samples a window integrates over
MIN_NODES = 5


@dataclass(frozen=True)
class WeakRows:
    """The weak-form rows of a record: which samples, which weights.

    Attributes
    ----------
    nodes : ndarray of int (n_nodes,)
        Sample indices where the library is evaluated.
    u_index : ndarray of int (n_nodes,)
        The sample whose input is held at each node (the segment's first: the last node
        of a segment is the next segment's first sample, where ``x`` is still continuous
        but ``u`` has already switched).
    value : scipy.sparse.csr_matrix (n_rows, n_nodes)
        Quadrature weights of ``∫ φ θ dt``.
    slope : scipy.sparse.csr_matrix (n_rows, n_nodes)
        Quadrature weights of ``-∫ φ' x dt``.
    groups : ndarray of int (n_rows,)
        The input segment of each row (for bagging over segments).
    width : int
        Samples per window.
    """

    nodes: NDArray
    u_index: NDArray
    value: sp.csr_matrix
    slope: sp.csr_matrix
    groups: NDArray
    width: int

    @property
    def n_rows(self) -> int:
        """Number of test functions (regression rows)."""
        return int(self.value.shape[0])


def _trapezoid(t: NDArray) -> NDArray:
    w = np.zeros_like(t)
    h = np.diff(t)
    w[:-1] += h / 2
    w[1:] += h / 2
    return w


def _window_weights(t: NDArray) -> tuple[NDArray, NDArray]:
    """``(w φ, -w φ')`` on the nodes ``t`` of one window, ``∫ φ = 1``."""
    tl, tr = t[0], t[-1]
    half = (tr - tl) / 2
    s = (t - tl) / half  # in [0, 2]: keeps the powers O(1)
    g = s * (2 - s)
    phi = g**_P
    dphi = _P * g ** (_P - 1) * (2 - 2 * s) / half
    w = _trapezoid(t)
    norm = float(np.sum(w * phi))
    return w * phi / norm, -w * dphi / norm


def weak_rows(t: NDArray, u: NDArray, mask: NDArray, width: int) -> WeakRows:
    """The test functions of every input segment of the training samples.

    Parameters
    ----------
    t, u : ndarray
        The record's grid and held inputs (time-first).
    mask : ndarray of bool (N,)
        Training samples; only these are nodes.
    width : int
        Samples per window (at least :data:`MIN_NODES`).

    Returns
    -------
    WeakRows
    """
    width = max(int(width), MIN_NODES)
    n = t.size
    nodes: list[NDArray] = []
    u_idx: list[NDArray] = []
    rows_v: list[tuple[int, NDArray, NDArray]] = []
    rows_d: list[NDArray] = []
    groups: list[int] = []
    offset = 0
    for g, (a, b) in enumerate(switch_segments(u)):
        seg = np.arange(a, min(b + 1, n))
        seg = seg[mask[seg]]
        if seg.size < MIN_NODES:
            continue
        starts = list(range(0, seg.size - width + 1, max(1, width // 2)))
        if not starts:
            starts, w_eff = [0], seg.size
        else:
            w_eff = width
            if starts[-1] + width < seg.size:
                starts.append(seg.size - width)
        for s0 in starts:
            pos = np.arange(s0, s0 + w_eff)
            v, d = _window_weights(t[seg[pos]])
            rows_v.append((offset, pos, v))
            rows_d.append(d)
            groups.append(g)
        nodes.append(seg)
        u_idx.append(np.full(seg.size, a))
        offset += seg.size
    if not nodes:
        empty = sp.csr_matrix((0, 0))
        return WeakRows(
            np.empty(0, int),
            np.empty(0, int),
            empty,
            empty.copy(),
            np.empty(0, int),
            width,
        )
    r_i = np.concatenate([np.full(p.size, i) for i, (_, p, _) in enumerate(rows_v)])
    c_i = np.concatenate([o + p for o, p, _ in rows_v])
    shape = (len(rows_v), offset)
    value = sp.csr_matrix((np.concatenate([v for *_, v in rows_v]), (r_i, c_i)), shape)
    slope = sp.csr_matrix((np.concatenate(rows_d), (r_i, c_i)), shape)
    return WeakRows(
        nodes=np.concatenate(nodes),
        u_index=np.concatenate(u_idx),
        value=value,
        slope=slope,
        groups=np.asarray(groups, int),
        width=width,
    )
