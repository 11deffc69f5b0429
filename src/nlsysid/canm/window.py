"""The pieces of Eq. 2 and Table 1: the Eq. 8 class, the stability case, the integration
window (settling time t_f, oscillation period t_cycle) and the ratio of the integrals."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nlsysid.canm.options import MEDIUM_MAX, MILD_MAX, CANMError, NoResponseError

# y_true counts as constant when its range is below this fraction of its magnitude
_CONSTANT_RTOL = 1e-8


def classify(delta0: float) -> str:
    """Eq. 8: ``"mild"`` (Δ0 ≤ 0.3), ``"medium"`` (0.3 < Δ0 ≤ 0.7), ``"high"`` (> 0.7).

    Raises
    ------
    ValueError
        If ``delta0`` is NaN or negative.
    """
    d = float(delta0)
    if math.isnan(d) or d < 0:
        raise ValueError(f"Δ0 must be a non-negative number, got {delta0!r}")
    if d <= MILD_MAX:
        return "mild"
    if d <= MEDIUM_MAX:
        return "medium"
    return "high"


def stability_case(eigenvalues: ArrayLike, eig_tol: float = 1e-6) -> str:
    """Table 1's case from the eigenvalues of the Jacobian at P.

    ``"unstable"`` if ``max Re λ > eig_tol ρ``, ``"marginal"`` if ``|max Re λ| ≤ eig_tol ρ``
    (``ρ`` the spectral radius; all-zero eigenvalues are marginal), else ``"stable"``.
    """
    ev = np.asarray(eigenvalues, dtype=complex)
    rho = float(np.max(np.abs(ev))) if ev.size else 0.0
    thr = eig_tol * rho
    re_max = float(np.max(ev.real)) if ev.size else 0.0
    if re_max > thr:
        return "unstable"
    if re_max >= -thr:
        return "marginal"
    return "stable"


def _interp_at(t: NDArray, y: NDArray, t_end: float) -> tuple[int, float]:
    """Index ``k`` of the last sample at or before ``t_end`` and ``y(t_end)`` (linear)."""
    k = int(np.searchsorted(t, t_end, side="right")) - 1
    k = min(max(k, 0), t.size - 1)
    if k == t.size - 1 or t_end <= t[k]:
        return k, float(y[k])
    s = (t_end - t[k]) / (t[k + 1] - t[k])
    return k, float(y[k] + s * (y[k + 1] - y[k]))


def integral_to(t: NDArray, y: NDArray, t_end: float) -> float:
    """Trapezoid integral of ``y`` over ``[t[0], t_end]``, the last partial interval with
    ``y`` interpolated linearly (continuous in ``t_end``)."""
    k, y_end = _interp_at(t, y, t_end)
    area = float(np.trapezoid(y[: k + 1], t[: k + 1])) if k > 0 else 0.0
    if t_end > t[k]:
        area += 0.5 * (y[k] + y_end) * (t_end - t[k])
    return area


def settling_time(
    t: NDArray, y: NDArray, y_inf: float, band: float
) -> tuple[float, bool]:
    """The time after which ``|y - y_inf| ≤ band · ref`` holds to the end of the record.

    ``ref = |y_inf - y(0)|`` (the total change), or the largest excursion ``max |y - y_inf|``
    when the output starts at its final value. The crossing is interpolated between
    samples. Returns ``(t_s, settled)``; ``settled`` is False (and ``t_s`` the last time)
    when the record ends outside the band.
    """
    e = np.asarray(y, dtype=float) - y_inf
    ref = abs(float(e[0]))
    if ref == 0.0:
        ref = float(np.max(np.abs(e)))
    if ref == 0.0:
        return float(t[0]), True
    b = band * ref
    out = np.flatnonzero(np.abs(e) > b)
    if out.size == 0:
        return float(t[0]), True
    k = int(out[-1])
    if k == t.size - 1:
        return float(t[-1]), False
    ek, ek1 = e[k], e[k + 1]
    target = b if ek > 0 else -b
    s = (target - ek) / (ek1 - ek)
    return float(t[k] + s * (t[k + 1] - t[k])), True


def cycle_time(t: NDArray, y: NDArray, eigenvalues: ArrayLike | None = None) -> float:
    """One period t_cycle of a sustained oscillation (Eq. 5).

    The time between the first two upward crossings of the mid-range level
    ``(max y + min y) / 2`` (interpolated); without two crossings ``2π / max|Im λ|`` of the
    given eigenvalues, else the record length.
    """
    y = np.asarray(y, dtype=float)
    s = y - 0.5 * (float(np.max(y)) + float(np.min(y)))
    k = np.flatnonzero((s[:-1] < 0) & (s[1:] >= 0))
    if k.size >= 2:
        tc = t[k] + (t[k + 1] - t[k]) * (-s[k]) / (s[k + 1] - s[k])
        return float(tc[1] - tc[0])
    span = float(t[-1] - t[0])
    if eigenvalues is not None:
        im = float(np.max(np.abs(np.imag(np.asarray(eigenvalues)))))
        if im > 0:
            return min(2.0 * math.pi / im, span)
    return span


def ratio(
    t: NDArray,
    y_true: NDArray,
    y_lin: NDArray,
    t_end: float,
    scale: tuple[float, float] | None,
) -> float:
    """Eq. 2 on ``[t[0], t_end]`` with the responses mapped by ``scale = (lo, range)``."""
    if scale is not None:
        lo, rng = scale
        y_true = (y_true - lo) / rng
        y_lin = (y_lin - lo) / rng
    it = integral_to(t, y_true, t_end)
    il = integral_to(t, y_lin, t_end)
    if it == 0.0:
        raise CANMError(
            "the integral of y_true over the window is zero: Δ0 (Eq. 2) is undefined"
        )
    return abs(it - il) / abs(it)


def minmax_scale(t: NDArray, y: NDArray, t_end: float) -> tuple[float, float]:
    """``(min, max - min)`` of ``y`` over ``[t[0], t_end]`` (interpolated end included)."""
    k, y_end = _interp_at(t, y, t_end)
    seg = np.append(y[: k + 1], y_end)
    lo, hi = float(np.min(seg)), float(np.max(seg))
    # a range within the integration error (rtol 1e-10) is no response: min-max scaling
    # would turn solver noise into an arbitrary Δ0
    if not hi - lo > _CONSTANT_RTOL * max(abs(lo), abs(hi)):
        raise NoResponseError(
            f"y_true is constant over the window (range {hi - lo:.3g} at level "
            f"{max(abs(lo), abs(hi)):.6g}): nothing is excited and the min-max "
            "normalisation (and Δ0) is undefined"
        )
    return lo, hi - lo
