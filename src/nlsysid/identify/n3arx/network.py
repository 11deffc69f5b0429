"""N3ARX's network and its free run (paper §3.3, Eq. 27), in standardised units.

The one-step map is ``F(phi) = s [W2 relu(W1 phi + b1) + b2 + L phi]`` (``s`` the target
scale), plus ``y(t-1)`` in increment form. The weights travel as a dict with the keys
:data:`PARAM_NAMES` and ``"target_scale"``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from nlsysid.identify.narx_data import (
    Lags,
    input_regressors,
    output_regressors,
    regressors,
)
from nlsysid.identify.narx_loops import (
    mlp_free_run_kernel,
    sensitivity_recursion_kernel,
)
from nlsysid.identify.narx_orders import envelope_weights

#: the weight arrays of the network, in the order of its parameter vector
PARAM_NAMES = ("W1", "b1", "W2", "b2", "L")


def n_weights(
    lags: Lags, width: int, n_outputs: int, n_inputs: int, linear_term: bool = True
) -> int:
    """Weights and biases of the one-hidden-layer network (and of its linear term)."""
    d = lags.n_regressors(n_outputs, n_inputs)
    return (
        width * (d + 1)
        + n_outputs * (width + 1)
        + (n_outputs * d if linear_term else 0)
    )


def mlp(w: dict[str, NDArray], x: NDArray) -> tuple[NDArray, NDArray]:
    """One-step map in standardised units, ``W2 relu(z) + b2 + L x`` with
    ``z = W1 x + b1`` (rows of ``x`` are regressor vectors); returns it and ``z``."""
    z = x @ w["W1"].T + w["b1"]
    return np.maximum(z, 0.0) @ w["W2"].T + w["b2"] + x @ w["L"].T, z


def one_step_pairs(
    lags: Lags, ys: NDArray, us: NDArray, increment: bool
) -> tuple[NDArray, NDArray]:
    """Regressors and one-step targets (``y(t)``, or ``y(t) - y(t-1)`` in increment
    form) of every sample; rows before the lags are NaN."""
    phi = regressors(ys, us, lags)
    target = ys - phi[:, : ys.shape[1]] if increment else ys
    return phi, target


def mlp_free_run(
    y0: NDArray,
    hidden_drive: NDArray,
    out_drive: NDArray,
    w1y: NDArray,
    w2: NDArray,
    ly: NDArray,
    na: int,
    increment: bool,
    mid: NDArray,
    half: NDArray,
) -> tuple[NDArray, int | None]:
    """Free run of the network in standardised units.

    The parts that depend only on the input are computed for all samples at once:
    ``hidden_drive`` (N, width) ``= W1u phi_u(t) + b1`` and ``out_drive`` (N, n_y)
    ``= Lu phi_u(t) + b2``; the loop adds the parts in the lagged outputs
    ``h = [y(t-1); ...; y(t-na)]``: ``y(t) = W2 relu(hidden_drive + W1y h) + out_drive
    + Ly h (+ y(t-1) in increment form)``, all already in output units. Returns the
    outputs and the first sample that left ``|y - mid| < half`` or became non-finite
    (None if none did); from that sample on the outputs are not written. The loop is
    :func:`~nlsysid.identify.narx_loops.mlp_free_run_kernel` (compiled).
    """
    n = hidden_drive.shape[0]
    n_warm, ny = y0.shape
    y = np.empty((n, ny))
    y[:n_warm] = y0
    hist = y0[n_warm - na : n_warm][::-1].ravel().copy()
    k = mlp_free_run_kernel(
        y,
        n_warm,
        hist,
        np.ascontiguousarray(hidden_drive, dtype=float),
        np.ascontiguousarray(out_drive, dtype=float),
        np.ascontiguousarray(w1y, dtype=float),
        np.ascontiguousarray(w2, dtype=float),
        np.ascontiguousarray(ly, dtype=float),
        bool(increment),
        np.ascontiguousarray(mid - half, dtype=float).reshape(ny),
        np.ascontiguousarray(mid + half, dtype=float).reshape(ny),
    )
    return y, (None if k < 0 else int(k))


def free_run(
    weights: dict[str, NDArray],
    lags: Lags,
    ys: NDArray,
    us: NDArray,
    mid: NDArray,
    half: NDArray,
    increment: bool,
) -> tuple[NDArray, int | None]:
    """Free run from the first ``max_lag`` samples of ``ys`` (standardised units, the
    bound ``|y - mid| < half`` in them too): :func:`mlp_free_run` of ``weights``
    (with lags per channel, on the envelope regressor with zero weight on the columns
    left out)."""
    n_y_reg = lags.na * ys.shape[1]
    phi_u = np.nan_to_num(input_regressors(us, lags.nb, lags.nk))
    d_env = n_y_reg + phi_u.shape[1]
    w1, b1 = envelope_weights(weights["W1"], lags, d_env), weights["b1"]
    ts = weights["target_scale"]
    w2 = weights["W2"] * ts[:, None]
    lin = envelope_weights(weights["L"], lags, d_env) * ts[:, None]
    hidden_drive = phi_u @ w1[:, n_y_reg:].T + b1
    out_drive = phi_u @ lin[:, n_y_reg:].T + weights["b2"] * ts
    return mlp_free_run(
        ys[: lags.max_lag],
        hidden_drive,
        out_drive,
        np.ascontiguousarray(w1[:, :n_y_reg]),
        w2,
        np.ascontiguousarray(lin[:, :n_y_reg]),
        lags.na,
        bool(increment),
        mid,
        half,
    )


def free_run_sensitivity(
    weights: dict[str, NDArray],
    names: tuple[str, ...],
    y_run: NDArray,
    phi_u: NDArray,
    na: int,
    n_warm: int,
    increment: bool,
    lags: Lags | None = None,
) -> NDArray:
    """Jacobian of a free run with respect to the network's parameters (forward mode).

    ``y_run`` (N, n_y) is the free run at ``weights`` (standardised units, the first
    ``n_warm`` samples measured), ``phi_u`` (N, .) its input regressors. With
    ``phi(t) = [y(t-1); ...; y(t-na); phi_u(t)]`` taken from the run itself, the output
    ``y(t) = s [W2 relu(W1 phi + b1) + b2 + L phi] (+ y(t-1))`` has the sensitivity
    recursion ``S(t) = D(t) + sum_i M_i(t) S(t-i)``: ``D`` the derivative at fixed
    ``phi`` (as in one-step training), ``M_i = s (W2 diag(relu') W1_{y,i} + L_{y,i})``
    (``+ I`` for ``i = 1`` in increment form) the derivative through the lagged outputs,
    ``S = 0`` on the measured warm-up. The parts that do not recur are computed for all
    samples at once; the recursion is the compiled
    :func:`~nlsysid.identify.narx_loops.sensitivity_recursion_kernel`. Memory: the
    returned array holds ``N n_y P`` floats (8 bytes each); building it holds the
    per-output blocks and their stacked copy besides, a few such arrays at once.
    ``lags`` (with ``na`` its envelope's) carries a column selection of lags per
    channel, if any: ``phi`` is then its kept columns.

    Returns
    -------
    ndarray (N, n_y, P)
        ``d y(t) / d p`` for the parameter vector of ``names`` (row-major blocks).
    """
    n, ny = y_run.shape
    w1, b1, w2, ts = (
        weights["W1"],
        weights["b1"],
        weights["W2"],
        weights["target_scale"],
    )
    lin = weights["L"]
    width, d = w1.shape
    nyr = na * ny
    phi = np.hstack([np.nan_to_num(output_regressors(y_run, na)), phi_u])
    # the recursion through the lagged outputs runs on the envelope's columns
    w1y = w1 if lags is None else envelope_weights(w1, lags, phi.shape[1])
    liny = lin if lags is None else envelope_weights(lin, lags, phi.shape[1])
    if lags is not None and lags.keep is not None:
        phi = phi[:, list(lags.keep)]
    z = phi @ w1.T + b1
    act = (z > 0).astype(float)
    h = z * act
    blocks_of: dict[str, list[NDArray]] = {k: [] for k in names}
    m = np.empty((n, ny, nyr))
    for k in range(ny):
        g = act * (ts[k] * w2[k])  # d y_k / d b1
        blocks_of["W1"].append((g[:, :, None] * phi[:, None, :]).reshape(n, -1))
        blocks_of["b1"].append(g)
        one = np.zeros((n, ny, width))
        one[:, k] = ts[k] * h
        blocks_of["W2"].append(one.reshape(n, -1))
        one = np.zeros((n, ny))
        one[:, k] = ts[k]
        blocks_of["b2"].append(one)
        if "L" in blocks_of:
            one = np.zeros((n, ny, d))
            one[:, k] = ts[k] * phi
            blocks_of["L"].append(one.reshape(n, -1))
        m[:, k] = g @ w1y[:, :nyr] + ts[k] * liny[k, :nyr]
    if increment:
        m[:, np.arange(ny), np.arange(ny)] += 1.0
    sens = np.stack(
        [np.hstack([blocks_of[name][k] for name in names]) for k in range(ny)], axis=1
    )
    sens[:n_warm] = 0.0
    sensitivity_recursion_kernel(
        sens, np.ascontiguousarray(m.reshape(n, ny, na, ny)), n_warm
    )
    return sens
