"""Lag orders per channel of a NARX model, as MATLAB's ``arx`` takes ``[na nb nk]``.

A multi-output ARX model has one polynomial per input-output pair: output ``i`` regresses
on ``y_j(t-1), ..., y_j(t-na[i][j])`` and on ``u_k(t-nk[i][k]), ...,
u_k(t-nk[i][k]-nb[i][k]+1)`` (``na`` an ``n_y x n_y`` matrix, ``nb`` and ``nk``
``n_y x n_u``). N3ARX has one network for all outputs, so its orders are per channel:
``na`` one count per output, ``nb`` and ``nk`` one per input. A scalar means the same order
for every pair or channel.

Every order structure is held as the *envelope* regressor of
:mod:`nlsysid.identify.narx_data` (the largest output lag, the smallest input delay, the
longest input window) and the indices of the columns a model (or one output row of it)
uses (:func:`kept_columns`): the lagged-regressor code, the free runs and their compiled
loops stay those of a scalar order, with zero weight on the columns left out.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from nlsysid.identify.base import IdentificationError
from nlsysid.identify.narx_data import Lags


def _whole(v: Any) -> bool:
    if isinstance(v, bool | np.bool_):
        return False
    if isinstance(v, int | np.integer):
        return True
    return isinstance(v, float) and v.is_integer()


def is_scalar(v: Any) -> bool:
    """A single order (an integer, or a whole float as YAML may give it)."""
    return _whole(v)


class OrderSpec:
    """Constraint: a (nested) list of integers ``>= minimum``, of depth ``depth`` at most
    (a scalar order is declared by its own ``Interval``).

    Only the entries are checked here; the shape depends on the data's channel counts and
    is checked by :func:`order_array` when the fit starts.
    """

    def __init__(self, minimum: int, depth: int, what: str) -> None:
        self.minimum, self.depth, self.what = minimum, depth, what

    def is_satisfied_by(self, v: Any) -> bool:
        try:
            a = np.asarray(v, dtype=object)
        except ValueError:  # ragged
            return False
        if not 1 <= a.ndim <= self.depth or a.size == 0:
            return False
        return all(_whole(x) and x >= self.minimum for x in a.ravel())

    def __str__(self) -> str:
        return f"{self.what} of integers >= {self.minimum}"


def order_array(
    who: str, name: str, value: Any, shape: tuple[int, ...], what: str
) -> NDArray[np.int64]:
    """``value`` (a scalar, or an array of exactly ``shape``) as an integer array of
    ``shape``; a wrong shape is a one-line error naming ``name`` and the expected shape."""
    if is_scalar(value):
        return np.full(shape, int(value), dtype=np.int64)
    try:
        a = np.asarray(value, dtype=float)
    except ValueError:
        a = None
    if a is not None and a.ndim == 1 and len(shape) == 2 and shape[0] == 1:
        a = a[None, :]  # one output: MATLAB's row vector of orders per input
    if a is None or a.shape != shape:
        got = "a ragged list" if a is None else f"shape {a.shape}"
        dims = " x ".join(str(s) for s in shape)
        raise IdentificationError(
            f"{who}: {name} must be a scalar or {dims} ({what}), got {got}: {value!r}"
        )
    return a.astype(np.int64)


def envelope(na: NDArray, nb: NDArray, nk: NDArray) -> Lags:
    """The smallest scalar lags whose regressor holds every pair's: the largest output
    lag, and the input window from the smallest delay to the longest reach (pairs with
    ``nb = 0`` take no input columns and do not count)."""
    used = nb > 0
    nk_min = int(nk[used].min()) if used.any() else int(nk.min())
    reach = int((nk + nb)[used].max()) if used.any() else nk_min + 1
    return Lags(max(int(na.max()), 1), max(reach - nk_min, 1), nk_min)


def kept_columns(
    env: Lags, na: NDArray, nb: NDArray, nk: NDArray, n_outputs: int, n_inputs: int
) -> tuple[int, ...]:
    """Indices, in ``env``'s regressor, of ``y_j(t-1..t-na[j])`` and
    ``u_k(t-nk[k]..t-nk[k]-nb[k]+1)`` (``na`` per output, ``nb`` and ``nk`` per input)."""
    cols = [
        (i - 1) * n_outputs + j
        for i in range(1, env.na + 1)
        for j in range(n_outputs)
        if i <= na[j]
    ]
    base = env.na * n_outputs
    for jj in range(env.nb):
        d = env.nk + jj
        cols += [
            base + jj * n_inputs + k
            for k in range(n_inputs)
            if nk[k] <= d < nk[k] + nb[k]
        ]
    return tuple(cols)


def order_candidates(
    na: Any, nb: Any, lag_grid: Iterable[Any]
) -> list[tuple[Any, Any]]:
    """The ``(na, nb)`` pairs to try when at least one of them is a list: fixed values as
    given, a free one (None) over ``lag_grid`` (with both free the scalar search of
    :func:`~nlsysid.identify.structure.lag_candidates` applies)."""
    grid = [int(v) for v in lag_grid]
    return [
        (a, b)
        for a in ([na] if na is not None else grid)
        for b in ([nb] if nb is not None else grid)
    ]


def as_list(a: NDArray) -> Any:
    """An order array as plain (nested) Python ints, for attributes and summaries."""
    return a.tolist()


def channel_lags(
    na: Any, nb: Any, nk: Any, n_outputs: int, n_inputs: int, who: str
) -> Lags:
    """The regressor of orders per channel: ``na`` one lag count per output, ``nb`` and
    ``nk`` one per input (a scalar: every channel), as the envelope with the columns
    kept (``keep`` None where that is every column: the scalar regressor itself)."""
    a = order_array(who, "na", na, (n_outputs,), "one per output")
    b = order_array(who, "nb", nb, (n_inputs,), "one per input")
    k = order_array(who, "nk", nk, (n_inputs,), "one per input")
    env = envelope(a, b, k)
    keep = kept_columns(env, a, b, k, n_outputs, n_inputs)
    if keep == tuple(range(env.n_regressors(n_outputs, n_inputs))):
        return env
    return replace(env, keep=keep)


def channel_orders(lags: Lags, n_outputs: int, n_inputs: int) -> tuple[Any, Any, Any]:
    """``(na, nb, nk)`` of ``lags``: ints without a column selection, else lists per
    channel read back from ``keep`` (an input with no columns reports ``nb = 0`` and
    the envelope's delay)."""
    if lags.keep is None:
        return lags.na, lags.nb, lags.nk
    keep = set(lags.keep)
    na = [
        sum((i - 1) * n_outputs + j in keep for i in range(1, lags.na + 1))
        for j in range(n_outputs)
    ]
    base = lags.na * n_outputs
    delays = [
        [lags.nk + jj for jj in range(lags.nb) if base + jj * n_inputs + k in keep]
        for k in range(n_inputs)
    ]
    nb = [len(d) for d in delays]
    nk = [min(d) if d else lags.nk for d in delays]
    return na, nb, nk


def envelope_weights(w: NDArray, lags: Lags, d_envelope: int) -> NDArray:
    """Weights ``w`` (rows, kept columns) laid out on the whole envelope regressor
    (rows, ``d_envelope``), zero on the columns left out: the free-run loops then run
    the envelope's lagged outputs unchanged."""
    if lags.keep is None:
        return w
    full = np.zeros((w.shape[0], d_envelope))
    full[:, list(lags.keep)] = w
    return full
