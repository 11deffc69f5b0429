"""Step 1, derivative-free: the weak (integral) form of ``dx/dt = Ξ θ(x, u)``.

The state is continuous and piecewise smooth (its derivative jumps where the held input
switches), so for a test function ``φ`` supported on a window ``[t_l, t_r]`` (Messenger &
Bortz 2021, weak SINDy), integration by parts gives

.. math::

    -\\int φ'(t)\\, x(t)\\, dt = \\int φ(t)\\, θ(x(t), u)\\, dt \\; Ξ^T ,

with no derivative of the data: the noise on ``x`` is averaged by ``φ'`` on the left and by
``φ`` on the right. A window may span input switches: ``u`` enters only ``θ``, which is
integrated, never differentiated (as in pysindy's weak form). ``φ(t) = ((t - t_l)(t_r -
t))^p``, normalised to unit integral (a row is then a weighted mean of ``dx/dt`` over the
window, in the units of a derivative row), with ``p = 4``: ``φ`` and its first derivatives
vanish at both ends, so the trapezoid rule on the samples is accurate to high order where
``θ`` is smooth, and to first order across a switch. ``n_windows`` windows of ``width``
samples are spread evenly over the training samples (pysindy's weak form draws 100 at
random). Only training samples are nodes (the paper protocol's random sub-grid is a
non-uniform grid for the trapezoid rule), each with its own held input.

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
    nodes, u_index : ndarray of int (n_theta,)
        The samples of the states and of the held input at which the library is
        evaluated: every training sample under its own input, then every interval's
        right end under the interval's input (the trapezoid rule per interval of the
        zero-order hold, so a switch costs no quadrature error of its own).
    x_nodes : ndarray of int (n_nodes,)
        The training samples (where ``x`` enters ``-∫ φ' x dt``).
    value : scipy.sparse.csr_matrix (n_rows, n_theta)
        Quadrature weights of ``∫ φ θ dt`` on ``(nodes, u_index)``.
    slope : scipy.sparse.csr_matrix (n_rows, n_nodes)
        Quadrature weights of ``-∫ φ' x dt`` on ``x_nodes``.
    groups : ndarray of int (n_rows,)
        The input segment of each window's centre (for bagging over segments).
    width : int
        Samples per window.
    """

    nodes: NDArray
    u_index: NDArray
    x_nodes: NDArray
    value: sp.csr_matrix
    slope: sp.csr_matrix
    groups: NDArray
    width: int

    @property
    def n_rows(self) -> int:
        """Number of test functions (regression rows)."""
        return int(self.value.shape[0])


def _window_weights(t: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """Trapezoid weights on the nodes ``t`` of one window, ``∫ φ = 1``.

    Returns the weights of ``θ`` at each interval's left and right end (both under the
    interval's held input) and those of ``-∫ φ' x`` at the nodes.
    """
    tl, tr = t[0], t[-1]
    half = (tr - tl) / 2
    s = (t - tl) / half  # in [0, 2]: keeps the powers O(1)
    g = s * (2 - s)
    phi = g**_P
    dphi = _P * g ** (_P - 1) * (2 - 2 * s) / half
    h = np.diff(t) / 2
    norm = float(np.sum(h * (phi[:-1] + phi[1:])))
    w = np.zeros_like(t)
    w[:-1] += h
    w[1:] += h
    return h * phi[:-1] / norm, h * phi[1:] / norm, -w * dphi / norm


def weak_rows(
    t: NDArray, u: NDArray, mask: NDArray, width: int, n_windows: int = 100
) -> WeakRows:
    """``n_windows`` test functions of ``width`` samples, spread evenly over the record.

    Parameters
    ----------
    t, u : ndarray
        The record's grid and held inputs (time-first).
    mask : ndarray of bool (N,)
        Training samples; only these are nodes (a window spans ``width`` consecutive
        training samples).
    width : int
        Samples per window (at least :data:`MIN_NODES`, at most the training samples).
    n_windows : int
        Number of windows (fewer when the record has fewer distinct positions).

    Returns
    -------
    WeakRows
    """
    nodes = np.flatnonzero(np.asarray(mask, bool))
    width = int(min(max(int(width), MIN_NODES), nodes.size))
    if nodes.size < MIN_NODES:
        empty = sp.csr_matrix((0, nodes.size))
        return WeakRows(
            nodes, nodes.copy(), empty, empty.copy(), np.empty(0, int), width
        )
    starts = np.unique(
        np.linspace(0, nodes.size - width, max(int(n_windows), 1)).round().astype(int)
    )
    seg_of = np.zeros(t.size, int)
    for g, (a, b) in enumerate(switch_segments(u)):
        seg_of[a:b] = g
    n = nodes.size
    lefts, rights, slopes, pos_all = [], [], [], []
    for s0 in starts:
        pos = np.arange(s0, s0 + width)
        lw, rw, d = _window_weights(t[nodes[pos]])
        lefts.append(lw)
        rights.append(rw)
        slopes.append(d)
        pos_all.append(pos)
    k = starts.size
    # θ columns: [θ(x_i, u_i) for every node i, θ(x_{i+1}, u_i) for every interval i]
    r_v = np.repeat(np.arange(k), 2 * (width - 1))
    c_v = np.concatenate([np.concatenate([p[:-1], n + p[:-1]]) for p in pos_all])
    v_v = np.concatenate(
        [np.concatenate([lw, rw]) for lw, rw in zip(lefts, rights, strict=True)]
    )
    value = sp.csr_matrix((v_v, (r_v, c_v)), (k, 2 * n - 1))
    r_s = np.repeat(np.arange(k), width)
    slope = sp.csr_matrix(
        (np.concatenate(slopes), (r_s, np.concatenate(pos_all))), (k, n)
    )
    centre = nodes[starts + width // 2]
    return WeakRows(
        nodes=np.concatenate([nodes, nodes[1:]]),
        u_index=np.concatenate([nodes, nodes[:-1]]),
        x_nodes=nodes,
        value=value,
        slope=slope,
        groups=seg_of[centre],
        width=width,
    )
