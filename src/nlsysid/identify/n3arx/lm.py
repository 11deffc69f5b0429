"""Levenberg-Marquardt for N3ARX: the minimiser, and one-step training (``solver="lm"``).

:func:`lm_minimise` is MATLAB ``trainlm``'s damping rule with early stopping; it also runs
the output-error fine-tuning (:mod:`~nlsysid.identify.n3arx.finetune_lm`). :func:`train_lm`
minimises Adam's objective, ``mean((F(phi) - y)^2) + 0.5 wd (|W1|^2 + |W2|^2)`` in
standardised units, from the same initial weights, with the exact Jacobian of the network
(piecewise linear in ``W1``, ``b1`` through the ReLU).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from nlsysid.blas_threads import one_blas_thread
from nlsysid.identify.n3arx.fit_data import FitData, val_free_run
from nlsysid.identify.n3arx.network import PARAM_NAMES, mlp
from nlsysid.identify.n3arx.start import Start
from nlsysid.identify.narx_data import Lags

#: the estimator's hyperparameters :func:`train_lm` takes
LM_PARAMS = ("max_iter", "lm_patience", "weight_decay", "early_stopping")

#: pairs per block of the LM normal equations: J'J is summed over blocks this long, so
#: that memory stays O(block x weights) and each block's J stays in the CPU's cache
GRAM_ROWS = 4096


@dataclass(frozen=True)
class ParamLayout:
    """Where each weight array sits in the parameter vector of an LM run (the linear
    term ``L`` is not a parameter without ``linear_term``)."""

    names: tuple[str, ...]
    shapes: tuple[tuple[int, ...], ...]
    cuts: tuple[int, ...]

    @classmethod
    def of(cls, weights: dict[str, Any], linear_term: bool) -> ParamLayout:
        names = PARAM_NAMES if linear_term else PARAM_NAMES[:4]
        shapes = tuple(tuple(np.shape(weights[k])) for k in names)
        cuts = np.cumsum([0] + [int(np.prod(sh)) for sh in shapes])
        return cls(names, shapes, tuple(int(c) for c in cuts))

    @property
    def size(self) -> int:
        return self.cuts[-1]

    def penalty(self, weight_decay: float) -> NDArray:
        """Per parameter, ``0.5 wd`` on the weight matrices ``W1``, ``W2``, else 0."""
        pen = np.zeros(self.size)
        for k in ("W1", "W2"):
            j = self.names.index(k)
            pen[self.cuts[j] : self.cuts[j + 1]] = 0.5 * float(weight_decay)
        return pen

    def pack(self, weights: dict[str, NDArray]) -> NDArray:
        return np.concatenate(
            [np.asarray(weights[k], dtype=float).ravel() for k in self.names]
        )

    def unpack(self, p: NDArray, fixed: dict[str, NDArray]) -> dict[str, NDArray]:
        """Views of ``p`` as weight arrays; those not in the vector taken from ``fixed``."""
        parts = zip(self.names, self.cuts[:-1], self.cuts[1:], self.shapes, strict=True)
        w = {k: p[a:b].reshape(sh) for k, a, b, sh in parts}
        return w | {k: fixed[k] for k in PARAM_NAMES if k not in w}


@dataclass(frozen=True)
class LMRun:
    """Outcome of :func:`lm_minimise`."""

    best_p: NDArray  # the kept iterate (the start unless a step beat its score)
    best_step: int
    best_score: float
    last_p: NDArray
    last_f: float
    steps: int
    stop: str  # "max_iter" | "converged" | "patience"


def lm_minimise(
    p: NDArray,
    f: float,
    payload: Any,
    normal_equations: Callable[[NDArray, Any], tuple[NDArray, NDArray]],
    evaluate: Callable[[NDArray], tuple[float, Any]],
    n_iter: int,
    score: Callable[[NDArray], float] | None,
    start_score: float,
    patience: int,
) -> LMRun:
    """Levenberg-Marquardt with MATLAB ``trainlm``'s damping and early stopping.

    Each step solves ``(a + mu I) step = -grad`` with ``(a, grad) =
    normal_equations(p, payload)`` and evaluates ``p + step`` (``evaluate(q)`` returns
    ``(value, payload)``); while that does not lower ``f`` (or the system is singular)
    ``mu`` grows 10x, after a step that does it shrinks 10x; ``mu`` starts at 1e-3 and
    the run ends ("converged") once it passes 1e10. After every step ``score(p)``
    (lower is better) is compared with the best so far, ``start_score`` being the
    start's; ``patience`` steps without a better one end the run. With ``score`` None
    every step is kept (the last one is the result).
    """
    mu, it, stop = 1e-3, 0, "max_iter"
    best_p, best_it, best, bad = p, 0, start_score, 0
    eye = np.eye(p.size)
    while it < n_iter:
        a, grad = normal_equations(p, payload)
        found = None
        while mu <= 1e10:
            try:
                step = np.linalg.solve(a + mu * eye, -grad)
            except np.linalg.LinAlgError:
                mu *= 10.0
                continue
            q = p + step
            value, new_payload = evaluate(q)
            if value < f:
                found = q
                break
            mu *= 10.0
        if found is None:
            stop = "converged"
            break
        it += 1
        p, f, payload, mu = found, value, new_payload, max(mu * 0.1, 1e-20)
        if score is None:
            best_p, best_it = p, it
            continue
        v = score(p)
        if v < best:
            best_p, best_it, best, bad = p, it, v, 0
        else:
            bad += 1
            if bad >= patience:
                stop = "patience"
                break
    return LMRun(best_p, best_it, best, p, f, it, stop)


def _normal_equations(
    w: dict[str, NDArray],
    x: NDArray,
    y: NDArray,
    p: NDArray,
    pen: NDArray,
    scale: float,
    linear_term: bool,
) -> tuple[NDArray, NDArray]:
    """Gauss-Newton matrix J'J (+ penalty) and gradient J'r (+ penalty) of the one-step
    objective at ``p`` (weights ``w``), summed over blocks of :data:`GRAM_ROWS` pairs so
    that J is never held whole."""
    n, d = x.shape
    ny, width = y.shape[1], w["W1"].shape[0]
    jtj = np.diag(pen)
    grad = pen * p
    for a in range(0, n, GRAM_ROWS):
        xb, yb = x[a : a + GRAM_ROWS], y[a : a + GRAM_ROWS]
        nb = xb.shape[0]
        pred, z = mlp(w, xb)
        r = (pred - yb) * scale
        h, act = np.maximum(z, 0.0), (z > 0).astype(float)
        for k in range(ny):
            # d pred_k / d (W1, b1, W2, b2[, L]); W2, b2, L act on output k only
            gk = act * w["W2"][k]  # d pred_k / d b1
            j_w2, j_b2 = np.zeros((nb, ny, width)), np.zeros((nb, ny))
            j_w2[:, k], j_b2[:, k] = h, 1.0
            blocks = [
                (gk[:, :, None] * xb[:, None, :]).reshape(nb, -1),
                gk,
                j_w2.reshape(nb, -1),
                j_b2,
            ]
            if linear_term:
                j_l = np.zeros((nb, ny, d))
                j_l[:, k] = xb
                blocks.append(j_l.reshape(nb, -1))
            jk = np.hstack(blocks) * scale
            jtj = jtj + jk.T @ jk
            grad = grad + jk.T @ r[:, k]
    return jtj, grad


def train_lm(
    st: Start,
    lags: Lags,
    data: FitData,
    *,
    iterations: int | None,
    linear_term: bool,
    max_iter: int,
    lm_patience: int,
    weight_decay: float,
    early_stopping: str,
) -> dict[str, Any]:
    """Levenberg-Marquardt on the one-step objective from ``st``.

    ``mu``'s rule is :func:`lm_minimise`'s; the run ends when ``mu`` passes 1e10 (no
    step helps: converged), after ``max_iter`` steps or after ``lm_patience`` steps
    without a better validation score (checked after every step, the start included).
    With ``iterations`` (the refit) exactly that many steps are taken and the last is
    kept.
    """
    x_fit, y_fit = st.phi[st.fit_ok], st.target[st.fit_ok] / st.tscale
    x_val, y_val = st.phi[st.val_ok], st.target[st.val_ok] / st.tscale
    init = {k: v.numpy().astype(float) for k, v in st.init.items()}
    layout = ParamLayout.of(init, linear_term)
    pen = layout.penalty(weight_decay)
    scale = 1.0 / np.sqrt(x_fit.shape[0] * y_fit.shape[1])

    def residual(p: NDArray, x: NDArray, y: NDArray) -> NDArray:
        with np.errstate(all="ignore"):
            return mlp(layout.unpack(p, init), x)[0] - y

    def objective(p: NDArray) -> float:
        r = residual(p, x_fit, y_fit)
        with np.errstate(all="ignore"):
            f = float(np.sum(r * r)) * scale**2 + float(pen @ (p * p))
        return f if np.isfinite(f) else np.inf

    def normal_equations(p: NDArray, _: Any = None) -> tuple[NDArray, NDArray]:
        w = layout.unpack(p, init)
        return _normal_equations(w, x_fit, y_fit, p, pen, scale, linear_term)

    def weights_of(p: NDArray) -> dict[str, NDArray]:
        w = layout.unpack(p, init)
        return {k: np.array(w[k], dtype=float) for k in PARAM_NAMES} | {
            "target_scale": st.tscale
        }

    def mse(p: NDArray, x: NDArray, y: NDArray) -> float:
        with np.errstate(all="ignore"):
            v = float(np.mean(residual(p, x, y) ** 2))
        return v if np.isfinite(v) else np.inf

    select = iterations is None and x_val.shape[0] > 0
    select &= early_stopping != "none"
    free_run = early_stopping == "free_run" and bool(data.val.any())

    def val_score(p: NDArray) -> float:
        if free_run:
            return val_free_run(weights_of(p), lags, data)
        return mse(p, x_val, y_val)

    n_iter = int(max_iter) if iterations is None else int(iterations)
    p = layout.pack(init)
    with one_blas_thread():
        run = lm_minimise(
            p,
            objective(p),
            None,
            normal_equations,
            lambda q: (objective(q), None),
            n_iter,
            val_score if select else None,
            val_score(p) if select else np.nan,
            int(lm_patience),
        )
    return {
        "weights": weights_of(run.best_p),
        "epochs": run.steps,
        "best_epoch": run.best_step,
        "train_loss": mse(run.best_p, x_fit, y_fit),
        "start_loss": st.start_loss,
        "val_loss": run.best_score if select else None,
        "val_one_step_last": mse(run.last_p, x_val, y_val) if x_val.shape[0] else None,
        "stop": run.stop,
    }
