"""Order of persistent excitation of a record's inputs (MATLAB ``pexcit``'s measure).

An input is persistently exciting of order ``n`` when the ``n x n`` covariance matrix of
``n`` consecutive lags, ``R_n = [r(i - j)]``, is positive definite (Ljung, *System
Identification*, 2nd ed., 1999, §13.2, Definition 13.2). The intuitive reading
(MATLAB's ``pexcit``): the order of a model that the input can estimate without
ambiguity. An input of order 0 cannot separate *any* input coefficient from the others.

Every model of this package has an offset (ARX's and N3ARX's bias, SINDy's constant
term, a plant's steady state), so the signal is taken **about its mean**: a constant
input is of order 0, not 1 as in Ljung's uncentred definition. This is the case of a
step applied at the first sample (``Step(t_step=0)``, the paper's step records): the
input never changes inside the record, so a black-box model learns nothing about how the
output depends on the input, and its prediction at another input level (the holdout
protocol's fresh step) is an extrapolation its training data cannot support. A grey-box
model carries that dependence in its equations (``learns_input_map = False`` on the
identifier). ``Step(t_step_fraction=0.25)`` puts the step inside the record instead.
"""

from __future__ import annotations

import warnings

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["ExcitationWarning", "excitation_order", "warn_if_unexciting"]

#: rows of the lagged data matrix per block of the Gram accumulation
_BLOCK = 8192


class ExcitationWarning(UserWarning):
    """The training input cannot identify the model's dependence on it."""


def excitation_order(
    u: ArrayLike, max_order: int | None = None, threshold: float = 1e-9
) -> NDArray[np.int64]:
    """Order of persistent excitation of each input channel, about its mean.

    Parameters
    ----------
    u : array_like (N, n_u) or (N,)
        Input samples, time first.
    max_order : int, optional
        Largest order tested, at most ``(N + 1) // 2``; default ``min(N // 3, 50)``
        (MATLAB ``pexcit``'s ``Maxnr``), at least 1 from two samples on.
    threshold : float
        A singular value of the lag covariance matrix counts when it exceeds
        ``threshold`` times the largest (``pexcit``'s default, 1e-9).

    Returns
    -------
    ndarray of int (n_u,)
        The rank of ``R_n`` at ``n = max_order``: 0 for a constant channel, 2 for a
        sinusoid over whole periods, ``max_order`` for white noise or a long PRBS. With finite data a single
        step inside the record counts as full order too (its shifted copies differ at one
        sample each): the measure is sharp only at 0.

    Raises
    ------
    ValueError
        If ``u`` is not finite, not 1-D or 2-D, or ``max_order`` / ``threshold`` are out
        of range.
    """
    a = np.asarray(u, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2:
        raise ValueError(f"u must be (N,) or (N, n_u), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError("u contains NaN or inf")
    n = a.shape[0]
    if max_order is None:
        # at least one lag once there are two samples (a 2-sample record can vary)
        top = min(max(n // 3, 1), 50) if n >= 2 else 0
    else:
        whole = isinstance(max_order, int | np.integer) and not isinstance(
            max_order, bool
        )
        if not whole or max_order < 1:
            raise ValueError(f"max_order must be a positive integer, got {max_order!r}")
        # n - top + 1 windows must be able to span top dimensions
        if max_order > (n + 1) // 2:
            raise ValueError(
                f"max_order = {max_order} needs at least {2 * max_order - 1} samples, "
                f"the record has {n}"
            )
        top = int(max_order)
    if not 0.0 < threshold < 1.0:
        raise ValueError(f"threshold must be in (0, 1), got {threshold!r}")
    orders = np.zeros(a.shape[1], dtype=np.int64)
    if top == 0:
        return orders
    for j in range(a.shape[1]):
        v = a[:, j] - a[:, j].mean()
        scale = np.max(np.abs(a[:, j]))
        # constant to round-off: the centred signal is noise at the level of eps
        if not np.max(np.abs(v)) > 64 * np.finfo(float).eps * max(scale, 1e-300):
            continue
        # R_n (times N) as the Gram matrix of the lagged data matrix, whose rows
        # t = top-1 .. N-1 hold v(t), ..., v(t-top+1); accumulated over blocks of rows
        # so that a long record needs no (N, top) copy
        lagged = np.lib.stride_tricks.sliding_window_view(v, top)
        gram = np.zeros((top, top))
        for row in range(0, lagged.shape[0], _BLOCK):
            block = lagged[row : row + _BLOCK]
            gram += block.T @ block
        eig = np.linalg.eigvalsh(gram)
        # eigenvalues of R_n are the squared singular values of the data matrix
        orders[j] = int(np.sum(eig > threshold * eig[-1]))
    return orders


def warn_if_unexciting(orders: NDArray[np.int64], who: str) -> None:
    """Issue an :class:`ExcitationWarning` naming every input channel of order 0."""
    flat = [f"u{i}" for i in np.flatnonzero(np.asarray(orders) == 0)]
    if flat:
        warnings.warn(
            f"{who}: input {', '.join(flat)} is constant in the training record "
            "(excitation order 0): the model cannot learn how the output depends on it, "
            "so a prediction at another input level is an extrapolation",
            ExcitationWarning,
            stacklevel=3,
        )
