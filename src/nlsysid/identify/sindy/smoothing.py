"""Smoothing of noisy states inside input segments, the window chosen from the data.

Used where the library must be evaluated on states rather than on integrals of them (the
weak form's right-hand side; ``smoothed_fd``), and where a term of the library is not
defined on the noisy states. A Savitzky-Golay filter (cubic) runs on each input segment of
the training samples separately: the state is smooth only between input switches.

The window is chosen by the discrepancy principle: the widest window (odd, from
:data:`MIN_WINDOW` up) whose residual ``x - smooth(x)`` has an RMS no larger than the
estimated noise level (:func:`~nlsysid.identify.sindy.noise_level.noise_sd`); a wider one
starts to flatten the signal itself. On a noise-free record that is the narrowest window.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.signal import savgol_filter

from nlsysid.simulate import switch_segments

#: narrowest and widest windows tried [samples]
MIN_WINDOW = 5
MAX_WINDOW = 51
_POLYORDER = 3


def _segments(u: NDArray, mask: NDArray, n: int) -> list[tuple[NDArray, bool]]:
    """Training samples of each segment plus the next segment's first sample (``x`` is
    continuous there), and whether that last sample is the segment's own (record end)."""
    out = []
    for a, b in switch_segments(u):
        seg = np.arange(a, min(b + 1, n))
        seg = seg[mask[seg]]
        if seg.size:
            out.append((seg, b >= n))
    return out


def smooth_segments(x: NDArray, u: NDArray, mask: NDArray, window: int) -> NDArray:
    """Savitzky-Golay smoothing of ``x`` per input segment (training samples only).

    A segment shorter than ``window`` gets the widest odd window it holds; one with fewer
    than :data:`MIN_WINDOW` samples is left as measured. Samples outside ``mask`` are
    returned unchanged.
    """
    x = np.asarray(x, dtype=float)
    out = x.copy()
    mask = np.asarray(mask, bool)
    # the segment's last sample belongs to the next segment as well: smoothed once, by
    # its own segment
    for seg, owns_last in _segments(u, mask, x.shape[0]):
        w = min(int(window), seg.size if seg.size % 2 else seg.size - 1)
        if w < MIN_WINDOW:
            continue
        sm = savgol_filter(x[seg], w, min(_POLYORDER, w - 2), axis=0, mode="interp")
        own = seg if owns_last else seg[:-1]
        out[own] = sm[: own.size]
    return out


def choose_window(x: NDArray, u: NDArray, mask: NDArray, sigma: NDArray) -> int:
    """The widest window whose residual RMS stays within the noise level ``sigma``.

    Per state the residual of each odd window from :data:`MIN_WINDOW` to
    :data:`MAX_WINDOW` is compared with ``sigma``; the window is the smallest over the
    states of the widest admissible one (:data:`MIN_WINDOW` when none is).
    """
    mask = np.asarray(mask, bool)
    sigma = np.asarray(sigma, dtype=float)
    best = MIN_WINDOW
    for w in range(MIN_WINDOW, MAX_WINDOW + 1, 2):
        r = x[mask] - smooth_segments(x, u, mask, w)[mask]
        if np.all(np.sqrt(np.mean(r**2, axis=0)) <= sigma):
            best = w
        else:
            break
    return best
