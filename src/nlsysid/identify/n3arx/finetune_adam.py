"""Fine-tuning of N3ARX on the multi-step simulation error of truncated rollouts, by Adam
(``finetune_solver="adam"``)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from nlsysid.identify.n3arx.fit_data import FitData, val_free_run
from nlsysid.identify.n3arx.network import PARAM_NAMES
from nlsysid.identify.narx_data import Lags, input_regressors

#: the estimator's hyperparameters :func:`finetune_adam` takes
FINETUNE_ADAM_PARAMS = (
    "finetune_steps",
    "finetune_horizon",
    "finetune_batch",
    "finetune_lr",
)


def rollout_starts(lags: Lags, data: FitData, horizon: int) -> NDArray:
    """Samples a rollout of ``horizon`` steps can start at: its initial lags
    ``y(s-1..s-na)`` are fitting samples and it ends inside the training record."""
    lag_ok = np.ones(data.ys.shape[0], dtype=bool)
    for i in range(1, lags.na + 1):
        lag_ok[i:] &= data.fit[:-i]
    lag_ok[: lags.max_lag] = False
    lag_ok[data.end - horizon + 1 :] = False
    return np.flatnonzero(lag_ok)


def finetune_adam(
    weights: dict[str, NDArray],
    lags: Lags,
    data: FitData,
    score0: float,
    seed: int,
    *,
    n_steps: int | None,
    linear_term: bool,
    finetune_steps: int,
    finetune_horizon: int,
    finetune_batch: int,
    finetune_lr: float,
) -> tuple[dict[str, NDArray], dict[str, Any]]:
    """Multi-step (simulation-error) fine-tuning over truncated rollouts.

    A rollout starts at ``s`` from measured lags ``y(s-1..s-na)`` that are fitting
    samples and runs ``finetune_horizon`` steps; the loss is the mean squared
    standardised error at the fitting samples it passes (validation and test samples
    carry no weight). Every ``finetune_steps // 10`` steps the validation free-run RMSE
    is measured and the best checkpoint (the one-step-trained weights, with score
    ``score0``, included) is kept. Without validation samples (the refit) exactly
    ``n_steps`` steps run and the last is kept.
    """
    t0 = time.perf_counter()
    ys, ny, na = data.ys, data.ys.shape[1], lags.na
    horizon = max(1, min(int(finetune_horizon), data.end - lags.max_lag))
    starts = rollout_starts(lags, data, horizon)
    record: dict[str, Any] = {"steps": 0, "horizon": horizon, "best_score": score0}
    if starts.size == 0:
        record["note"] = "no rollout window has fitting samples as its initial lags"
        return weights, record
    dt = torch.float64
    u_reg = torch.as_tensor(
        np.nan_to_num(input_regressors(data.us, lags.nb, lags.nk)), dtype=dt
    )
    y_t = torch.as_tensor(ys, dtype=dt)
    w_t = torch.as_tensor(data.fit, dtype=dt)
    ts = torch.as_tensor(weights["target_scale"], dtype=dt)
    params = [
        torch.tensor(weights[k], dtype=dt, requires_grad=True) for k in PARAM_NAMES
    ]
    w1, b1, w2, b2, lin = params
    if not linear_term:
        lin.requires_grad_(False)
    trainable = [p for p in params if p.requires_grad]
    opt = torch.optim.Adam(trainable, lr=finetune_lr, fused=True)
    g = torch.Generator().manual_seed(seed)
    starts_t = torch.as_tensor(starts)
    steps_ar = torch.arange(horizon)
    lag_ar = torch.arange(1, na + 1)
    # lags per channel: the network sees the kept columns of the envelope regressor
    keep = None if lags.keep is None else torch.as_tensor(lags.keep)
    best_w, best_score = weights, score0
    # without validation samples (the refit) run exactly n_steps and keep the end
    select = bool(data.val.any())
    n_steps = int(finetune_steps) if n_steps is None else int(n_steps)
    every = max(1, int(finetune_steps) // 10)
    best_step = 0
    losses: list[float] = []
    for step in range(1, n_steps + 1):
        pick = starts_t[torch.randint(starts.size, (int(finetune_batch),), generator=g)]
        idx = pick[:, None] + steps_ar[None, :]  # (B, H) target times
        hist = y_t[pick[:, None] - lag_ar[None, :]].reshape(pick.shape[0], na * ny)
        outs = []
        for k in range(horizon):
            phi = torch.cat([hist, u_reg[idx[:, k]]], dim=1)
            if keep is not None:
                phi = phi[:, keep]
            v = (torch.relu(phi @ w1.T + b1) @ w2.T + b2 + phi @ lin.T) * ts
            if data.increment:
                v = v + hist[:, :ny]
            outs.append(v)
            hist = torch.cat([v, hist[:, : (na - 1) * ny]], dim=1)
        pred = torch.stack(outs, dim=1)  # (B, H, n_y)
        wgt = w_t[idx][..., None]
        loss = torch.sum(wgt * (pred - y_t[idx]) ** 2) / torch.clamp(
            wgt.sum() * ny, min=1
        )
        opt.zero_grad()
        loss.backward()
        # recurrent rollouts can have exploding gradients: clip the step's norm
        torch.nn.utils.clip_grad_norm_(trainable, 1.0)
        opt.step()
        losses.append(loss.item())
        if not np.isfinite(losses[-1]):
            break
        if step % every == 0 or step == n_steps:
            cand = {
                k: p.detach().numpy().astype(float).copy()
                for k, p in zip(PARAM_NAMES, params, strict=True)
            }
            cand["target_scale"] = weights["target_scale"]
            s = val_free_run(cand, lags, data)
            if s < best_score or not select:
                best_w, best_score, best_step = cand, s, step
    return best_w, record | {
        "steps": len(losses),
        "final_loss": losses[-1] if losses else None,
        "best_score": best_score,
        "improved": best_w is not weights,
        "best_step": best_step,
        "seconds": time.perf_counter() - t0,
    }
