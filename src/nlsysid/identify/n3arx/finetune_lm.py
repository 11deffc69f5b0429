"""Fine-tuning of N3ARX by Levenberg-Marquardt on the error of the whole free run
(output-error training, ``finetune_solver="lm"``): with noisy outputs the one-step
(equation-error) fit is biased and the output-error fit is not."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from nlsysid.blas_threads import one_blas_thread
from nlsysid.identify.n3arx.fit_data import FitData, val_free_run
from nlsysid.identify.n3arx.lm import ParamLayout, lm_minimise
from nlsysid.identify.n3arx.network import free_run_sensitivity
from nlsysid.identify.narx_data import Lags, input_regressors

#: the estimator's hyperparameters :func:`finetune_lm` takes
FINETUNE_LM_PARAMS = ("finetune_steps", "weight_decay", "lm_patience")


def finetune_lm(
    weights: dict[str, NDArray],
    lags: Lags,
    data: FitData,
    score0: float,
    *,
    n_steps: int | None,
    linear_term: bool,
    finetune_steps: int,
    weight_decay: float,
    lm_patience: int,
) -> tuple[dict[str, NDArray], dict[str, Any]]:
    """Levenberg-Marquardt on the free-run (simulation) error of the training record.

    The objective is the mean squared standardised error of the free run from the
    record's first sample at the fitting samples it passes (in output units, not in the
    one-step objective's target units: in increment form the target scale is small, so
    the same penalty ``0.5 wd (|W1|^2 + |W2|^2)`` weighs more here than in one-step
    training; the Adam fine-tuning has none); its Jacobian comes from
    :func:`~nlsysid.identify.n3arx.network.free_run_sensitivity`. A step whose free run
    leaves the divergence bound counts as no improvement (the damping grows). ``mu``'s
    rule, the stop past 1e10 and ``lm_patience`` on the validation free-run RMSE
    (checked after every step; the starting weights, with score ``score0``, are kept
    unless a step beats them) are those of
    :func:`~nlsysid.identify.n3arx.lm.lm_minimise`. Without validation samples (the
    refit) exactly ``n_steps`` steps run and the last is kept.
    """
    t0 = time.perf_counter()
    end, m0 = data.end, lags.max_lag
    ys, us = data.ys[:end], data.us[:end]
    ny = ys.shape[1]
    layout = ParamLayout.of(weights, linear_term)
    pen = layout.penalty(weight_decay)
    phi_u = np.nan_to_num(input_regressors(us, lags.nb, lags.nk))
    scored = data.fit[:end].copy()
    scored[:m0] = False
    idx = np.flatnonzero(scored)
    record: dict[str, Any] = {"steps": 0, "solver": "lm", "best_score": score0}
    if idx.size == 0:
        record["note"] = "no fitting sample after the warm-up"
        return weights, record
    scale = 1.0 / np.sqrt(idx.size * ny)

    def weights_of(p: NDArray) -> dict[str, NDArray]:
        w = {k: v.copy() for k, v in layout.unpack(p, weights).items()}
        return w | {"target_scale": weights["target_scale"]}

    def run(p: NDArray) -> tuple[float, NDArray | None]:
        """Objective and free run (inf and None if the run leaves the bound)."""
        with np.errstate(all="ignore"):
            y_run, k_fail = data.run(weights_of(p), lags, ys, us)
            if k_fail is not None:
                return np.inf, None
            r = (y_run[idx] - ys[idx]) * scale
            f = float(np.sum(r * r) + pen @ (p * p))
        return (f, y_run) if np.isfinite(f) else (np.inf, None)

    def normal_equations(p: NDArray, y_run: NDArray) -> tuple[NDArray, NDArray]:
        sens = free_run_sensitivity(
            weights_of(p), layout.names, y_run, phi_u, lags.na, m0, data.increment, lags
        )
        jac = sens[idx].reshape(-1, layout.size) * scale
        r = ((y_run[idx] - ys[idx]) * scale).ravel()
        return jac.T @ jac + np.diag(pen), jac.T @ r + pen * p

    select = bool(data.val.any())
    n_iter = int(finetune_steps) if n_steps is None else int(n_steps)
    p = layout.pack(weights)
    f, y_run = run(p)
    if y_run is None:  # the start itself leaves the bound: nothing to linearise
        record |= {
            "final_loss": None,
            "improved": False,
            "best_step": 0,
            "stop": "start diverged",
        }
        return weights, record | {"seconds": time.perf_counter() - t0}

    def val_score(q: NDArray) -> float:
        return val_free_run(weights_of(q), lags, data)

    with one_blas_thread():
        res = lm_minimise(
            p,
            f,
            y_run,
            normal_equations,
            run,
            n_iter,
            val_score if select else None,
            score0,
            int(lm_patience),
        )
    kept = res.best_step > 0
    return (weights_of(res.best_p) if kept else weights), record | {
        "steps": res.steps,
        "final_loss": res.last_f if res.steps else None,
        "best_score": res.best_score,
        "improved": kept,
        "best_step": res.best_step,
        "stop": res.stop,
        "seconds": time.perf_counter() - t0,
    }
