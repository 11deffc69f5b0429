"""The measurement-noise level of a record, estimated from the record itself.

Between input switches a zero-order-hold response is smooth, so its k-th differences on
the sample grid are tiny, while white noise of standard deviation σ gives k-th differences
of standard deviation ``σ sqrt(C(2k, k))``. The estimate is the median absolute deviation
of the 4th differences inside each input segment (robust to the few that straddle a fast
transient), scaled to σ (Gaussian consistency ``1/0.6745``). It is what the estimators'
``"auto"`` settings read: a record whose every state has an estimated SNR above
:data:`CLEAN_SNR_DB` is treated as noise-free.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from nlsysid.simulate import switch_segments

#: order of the differences
_ORDER = 4
#: above this estimated SNR [dB] in every state a record counts as noise-free (an exact
#: simulation's smoothness floor sits far above it, 1 % noise far below)
CLEAN_SNR_DB = 60.0


def noise_sd(x: NDArray, u: NDArray, mask: NDArray | None = None) -> NDArray:
    """Estimated standard deviation of white measurement noise on each column of ``x``.

    Parameters
    ----------
    x : ndarray (N, n_x)
        The measured states (time-first).
    u : ndarray (N, n_u)
        The held inputs (their switches cut the record into smooth arcs).
    mask : ndarray of bool (N,), optional
        Samples that may be read (the training samples); runs of consecutive readable
        samples inside a segment are differenced.

    Returns
    -------
    ndarray (n_x,)
        σ per state (0 where no segment is long enough to difference).
    """
    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    ok = np.ones(n, bool) if mask is None else np.asarray(mask, bool)
    diffs = []
    for a, b in switch_segments(u):
        seg = np.arange(a, min(b + 1, n))
        # consecutive readable samples only: a gap would make the difference a stencil
        # on an uneven grid
        for run in np.split(seg, np.flatnonzero(~ok[seg]) + 1):
            run = run[ok[run]]
            if run.size > _ORDER + 1:
                diffs.append(np.diff(x[run], n=_ORDER, axis=0))
    if not diffs:
        return np.zeros(x.shape[1])
    d = np.vstack(diffs)
    mad = np.median(np.abs(d - np.median(d, axis=0)), axis=0) / 0.6745
    return mad / math.sqrt(math.comb(2 * _ORDER, _ORDER))


def snr_db(
    x: NDArray, u: NDArray, mask: NDArray | None = None, sigma: NDArray | None = None
) -> NDArray:
    """Estimated SNR per state [dB]: ``20 log10(std(x) / σ)`` (inf where σ is 0);
    ``sigma`` is :func:`noise_sd` when already computed."""
    x = np.asarray(x, dtype=float)
    sel = slice(None) if mask is None else np.asarray(mask, bool)
    sd = np.std(x[sel], axis=0)
    sig = noise_sd(x, u, mask) if sigma is None else np.asarray(sigma, float)
    with np.errstate(divide="ignore"):
        return np.where(
            sig > 0, 20.0 * np.log10(sd / np.where(sig > 0, sig, 1.0)), np.inf
        )


def is_noisy(x: NDArray, u: NDArray, mask: NDArray | None = None) -> bool:
    """Whether any state's estimated SNR is below :data:`CLEAN_SNR_DB`."""
    return bool(np.any(snr_db(x, u, mask) < CLEAN_SNR_DB))
