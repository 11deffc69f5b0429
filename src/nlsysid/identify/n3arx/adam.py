"""One-step (series-parallel) training of N3ARX by mini-batch Adam (``solver="adam"``).

The objective is the one-step MSE in standardised target units plus an L2 penalty
``0.5 wd (|W1|^2 + |W2|^2)`` on the network's weight matrices only, so that the decay
shrinks the model towards its linear term (the linear term and the biases are not
decayed). The learning rate follows a cosine decay to 1 % over ``schedule_epochs``;
early stopping keeps the checkpoint with the best validation score.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from nlsysid.identify.n3arx.fit_data import FitData, val_free_run
from nlsysid.identify.n3arx.mlp_adam import FusedAdam, forward, loss_and_grads
from nlsysid.identify.n3arx.network import PARAM_NAMES
from nlsysid.identify.n3arx.start import Start
from nlsysid.identify.narx_data import Lags

#: the estimator's hyperparameters :func:`train_adam` takes
ADAM_PARAMS = (
    "epochs",
    "batch_size",
    "learning_rate",
    "weight_decay",
    "lr_decay",
    "patience",
    "eval_every",
    "early_stopping",
)


def cosine_rate(learning_rate: float, epoch: int, epochs: int) -> float:
    """The rate of ``epoch`` (from 1): cosine annealing to 1 % over ``epochs`` (the
    refit follows the same schedule): late epochs move little, so the free-run quality
    of successive checkpoints stops jumping about."""
    frac = (epoch - 1) / max(int(epochs), 1)
    return float(learning_rate * (0.01 + 0.99 * 0.5 * (1 + np.cos(np.pi * frac))))


def train_adam(
    st: Start,
    lags: Lags,
    data: FitData,
    *,
    n_epochs: int,
    linear_term: bool,
    epochs: int,
    batch_size: int,
    learning_rate: float,
    weight_decay: float,
    lr_decay: bool,
    patience: int,
    eval_every: int,
    early_stopping: str,
) -> dict[str, Any]:
    """Adam from ``st`` for at most ``n_epochs`` epochs (the learning-rate schedule runs
    over ``epochs``), with early stopping (or, without
    validation samples or with ``early_stopping="none"``, keeping the last epoch).

    The steps are those of autograd and ``torch.optim.Adam(fused=True)``, bit for bit,
    written out in :mod:`~nlsysid.identify.n3arx.mlp_adam`. With
    ``early_stopping="free_run"`` the validation free-run RMSE is checked every
    ``eval_every`` epochs (epoch 0, the start, included); ``patience`` epochs without a
    better score end the run.
    """
    tscale, g, dt = st.tscale, st.generator, torch.float64
    x_fit = torch.as_tensor(st.phi[st.fit_ok], dtype=dt)
    y_fit = torch.as_tensor(st.target[st.fit_ok] / tscale, dtype=dt)
    x_val = torch.as_tensor(st.phi[st.val_ok], dtype=dt)
    y_val = torch.as_tensor(st.target[st.val_ok] / tscale, dtype=dt)
    has_val = x_val.shape[0] > 0
    w = [st.init[k] for k in PARAM_NAMES]
    n_trained = 5 if linear_term else 4
    wd = float(weight_decay)
    opt = FusedAdam(w[:n_trained])

    def snapshot() -> list[torch.Tensor]:
        return [p.clone() for p in w]

    def as_numpy(state: list[torch.Tensor]) -> dict[str, NDArray]:
        out = {
            k: v.numpy().astype(float).copy()
            for k, v in zip(PARAM_NAMES, state, strict=True)
        }
        return out | {"target_scale": tscale}

    def one_step_val() -> float:
        with torch.no_grad():
            return torch.mean((forward(w, x_val) - y_val) ** 2).item()

    keep_last = early_stopping == "none" or not has_val
    free_run = early_stopping == "free_run" and bool(data.val.any())

    def val_score() -> float:
        """The early-stopping criterion (lower is better)."""
        if free_run:
            return val_free_run(as_numpy(snapshot()), lags, data)
        if keep_last:  # no early stopping: every epoch "improves", the last is kept
            return -float(len(train_hist))
        v = one_step_val()
        return v if np.isfinite(v) else np.inf

    n = x_fit.shape[0]
    bs = min(int(batch_size), n)
    every = int(eval_every) if free_run else 1
    train_hist: list[float] = []
    # epoch 0: the initial model (the linear least-squares fit, with linear_term)
    best_val, best_state, best_epoch, bad = val_score(), snapshot(), 0, 0
    epoch, n_epochs = 0, int(n_epochs)
    lr = float(learning_rate)
    for epoch in range(1, n_epochs + 1):
        if lr_decay:
            lr = cosine_rate(learning_rate, epoch, epochs)
        perm = torch.randperm(n, generator=g)
        # one gather per epoch; the batches are then contiguous slices of it
        x_ep, y_ep = x_fit[perm], y_fit[perm]
        total = 0.0
        # no autograd anywhere in the loop: inference mode skips its dispatch
        with torch.inference_mode():
            for i in range(0, n, bs):
                x_b, y_b = x_ep[i : i + bs], y_ep[i : i + bs]
                mse, grads = loss_and_grads(w, x_b, y_b, wd, n_trained)
                opt.step(grads, lr)
                total += mse.item() * x_b.shape[0]
        train_hist.append(total / n)
        if not np.isfinite(train_hist[-1]):
            break
        if epoch % every and epoch != n_epochs:
            continue
        vl = val_score()
        if vl < best_val:
            best_val, best_epoch, bad = vl, epoch, 0
            best_state = snapshot()
        else:
            bad += every
            if bad >= patience:
                break
    return {
        "weights": as_numpy(best_state),
        "epochs": epoch,
        "best_epoch": best_epoch,
        "train_loss": train_hist[best_epoch - 1] if best_epoch else None,
        "start_loss": st.start_loss,
        "val_loss": best_val,
        "val_one_step_last": one_step_val() if has_val else None,
    }
