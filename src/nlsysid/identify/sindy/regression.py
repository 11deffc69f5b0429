"""Steps 3-4 of the kSINDYc/SINDYc fit: the scaled sparse regression (paper Eq. 17).

**Scaling.** The variables span 1e-10 to 1e10, so every column of Θ is divided by its RMS
over the derivative samples and every derivative by its RMS (equivalently: time made
dimensionless per equation by ``τ_i = rms(x_i)/rms(dx_i/dt)``). It is a pure
multiplication per column, so the sparsity pattern stays that of the physical terms
(centring would split ``Ca exp(-E/RT)`` into two columns). A scaled coefficient is the RMS
contribution of its term to its equation in units of that equation's RMS derivative, which
makes one λ ∈ (0, 10] meaningful for every plant and equation. The rows are divided by
``sqrt(n)`` (``alpha`` is then a ridge weight relative to unit-RMS columns) and compressed
exactly by a QR factorisation (:func:`compress_rows`).

**STLSQ** is pysindy's (``threshold=λ, alpha, max_iter, unbias=True``: ridge steps with
hard thresholding until the support settles, then OLS on the support), its ridge steps
solved by SVD (:class:`SVDSTLSQ`): the libraries are ill-conditioned (the CSTR's ``T``
varies by ±2 % around 440 K, so ``1, T, T^2`` are nearly collinear), and the default
Cholesky solve of the normal equations squares the condition number and loses the true
support. ``alpha = 1e-12`` damps only numerically degenerate directions (singular values
below ~1e-6 relative): the bioreactor's data lie on the invariant line
``X + Yxs S = Yxs Sin``, where ``Sin D - S D = X D / Yxs`` exactly, and with ``alpha = 0``
the pseudo-inverse spreads weight over such exactly dependent columns.
"""

from __future__ import annotations

import hashlib
import math
import warnings
from typing import Any

import numpy as np
import pysindy as ps
from numpy.typing import NDArray

#: SVDs of column subsets kept per fit (the same supports recur across targets and λ)
_SVD_CACHE_SIZE = 128


class SVDSTLSQ(ps.STLSQ):
    """pysindy's STLSQ, its ridge step solved by one numpy SVD.

    The algorithm is pysindy's (threshold, re-solve on the survivors, ``unbias``); only
    ``_regress`` is replaced by the arithmetic of scikit-learn's ``solver="svd"``
    (singular values below 1e-15 dropped) without its per-call input validation, which
    costs more than the linear algebra of these small problems (a sweep makes thousands
    of ridge steps). With ``svd_cache`` (a dict) set, the SVD of a column subset is
    computed once per fit: every target's and every λ's first step is on the full library.
    """

    def _regress(
        self, x: NDArray, y: NDArray, dim: int, sparse_sub: NDArray
    ) -> NDArray:
        if self.sparse_ind is not None:  # pragma: no cover - not used here
            return super()._regress(x, y, dim, sparse_sub)
        x = np.ascontiguousarray(x)
        cache = getattr(self, "svd_cache", None)
        key = None
        if (
            cache is not None
        ):  # a 128-bit digest: collisions are not a practical concern
            key = (x.shape, hashlib.blake2b(x.tobytes(), digest_size=16).digest())
        if key is not None and key in cache:
            u_, s, vt = cache[key]
        else:
            u_, s, vt = np.linalg.svd(x, full_matrices=False)
            if key is not None:
                if len(cache) >= _SVD_CACHE_SIZE:
                    cache.clear()
                cache[key] = (u_, s, vt)
        d = np.zeros_like(s)
        nz = s > 1e-15
        d[nz] = s[nz] / (s[nz] ** 2 + self.alpha)
        self.iters += 1
        return vt.T @ (d * (u_.T @ np.asarray(y)))


def stlsq(
    a_mat: NDArray,
    b_mat: NDArray,
    lam: float,
    *,
    alpha: float,
    max_iter: int,
    svd_cache: dict[Any, Any] | None = None,
) -> NDArray:
    """Eq. 17 on the (scaled, compressed) problem; coefficients ``(n_targets, p)``.

    Parameters
    ----------
    a_mat, b_mat : ndarray
        Library columns and derivatives (:func:`scaled_problem`).
    lam : float
        STLSQ threshold λ.
    alpha, max_iter
        Ridge weight and iterations of pysindy's ``STLSQ`` (``unbias=True``).
    svd_cache : dict, optional
        SVDs shared between calls of one fit (:class:`SVDSTLSQ`).
    """
    opt = SVDSTLSQ(
        threshold=lam,
        alpha=alpha,
        max_iter=int(max_iter),
        ridge_kw={"solver": "svd"},
        unbias=True,
    )
    opt.svd_cache = svd_cache
    with warnings.catch_warnings():
        # "eliminated all coefficients" and non-convergence are sweep outcomes here
        warnings.simplefilter("ignore")
        opt.fit(a_mat, b_mat)
    return np.asarray(opt.coef_, dtype=float).reshape(b_mat.shape[1], -1)


def compress_rows(a_mat: NDArray, b_mat: NDArray) -> tuple[NDArray, NDArray]:
    """An equivalent regression with ``p + m`` rows instead of ``n`` (exact, not approximate).

    With ``[A B] = Q R`` (Householder QR, Q orthonormal), every residual ``A_S w - b_i``
    over any column subset ``S`` lies in ``range(Q)``, so ``||A_S w - b_i|| =
    ||R_A[:, S] w - R_B[:, i]||``: least squares, ridge and thresholding on ``(R_A, R_B)``
    give the same coefficients as on ``(A, B)``, in ``O((p + m)^3)`` per solve instead of
    ``O(n p^2)`` (STLSQ re-solves for every λ and iteration). The rows are divided by
    ``sqrt(n)`` first, so that ``alpha`` is a ridge weight relative to unit-RMS columns.
    """
    n, p = a_mat.shape
    ab = np.hstack([a_mat, b_mat]) / math.sqrt(n)
    if n <= ab.shape[1]:
        return ab[:, :p], ab[:, p:]
    r = np.linalg.qr(ab, mode="r")
    return r[:, :p], r[:, p:]


def scaled_problem(theta: NDArray, x_dot: NDArray, scaling: bool) -> dict[str, NDArray]:
    """The regression of ``x_dot`` on ``theta``, RMS-scaled and row-compressed.

    Returns
    -------
    dict
        ``a``, ``b``: the compressed problem (:func:`compress_rows`); ``cs``, ``ds``: the
        column and derivative RMS (ones when ``scaling`` is False), so that the physical
        coefficients are ``coef_scaled * ds[:, None] / cs[None, :]``.
    """
    if scaling:
        cs = np.sqrt(np.mean(theta**2, axis=0))
        ds = np.sqrt(np.mean(x_dot**2, axis=0))
        cs = np.where(cs > 0, cs, 1.0)
        ds = np.where(ds > 0, ds, 1.0)
    else:
        cs = np.ones(theta.shape[1])
        ds = np.ones(x_dot.shape[1])
    a_mat, b_mat = compress_rows(theta / cs, x_dot / ds)
    return {"a": a_mat, "b": b_mat, "cs": cs, "ds": ds}


def least_squares_on(a_mat: NDArray, b_mat: NDArray, support: NDArray) -> NDArray:
    """Ordinary least squares of each target on its own columns ``support[i]``.

    ``a_mat, b_mat`` are a (scaled, compressed) problem; ``support`` is boolean
    ``(n_targets, p)``. Returns ``(n_targets, p)`` with zeros off the support.
    """
    coef = np.zeros((b_mat.shape[1], a_mat.shape[1]))
    for i in range(b_mat.shape[1]):
        cols = np.flatnonzero(support[i])
        if cols.size:
            coef[i, cols] = np.linalg.lstsq(a_mat[:, cols], b_mat[:, i], rcond=None)[0]
    return coef
