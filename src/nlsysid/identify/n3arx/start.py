"""The starting point of one N3ARX training run, shared by every solver."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import NDArray

from nlsysid.identify.n3arx.fit_data import FitData
from nlsysid.identify.n3arx.network import mlp, one_step_pairs
from nlsysid.identify.narx_data import Lags, pair_mask


@dataclass(frozen=True)
class Start:
    """One-step pairs, target scale and initial weights of one training run."""

    phi: NDArray
    target: NDArray
    fit_ok: NDArray
    val_ok: NDArray
    tscale: NDArray
    init: dict[str, torch.Tensor]  # keys PARAM_NAMES
    start_loss: float  # one-step MSE of ``init`` on the fitting pairs (target units)
    generator: torch.Generator  # after the initial draws


def initial(
    lags: Lags, width: int, data: FitData, seed: int, linear_term: bool
) -> Start:
    """One-step pairs, target scale and initial weights of one training run.

    Every solver starts from the same point: PyTorch's ``nn.Linear`` initialisation
    drawn from a generator seeded with ``seed`` and, with the linear term, the
    least-squares linear model with a zero output layer.
    """
    ok = pair_mask(data.mask, lags)
    fit_ok, val_ok = ok & data.fit, ok & data.val
    phi, target = one_step_pairs(lags, data.ys, data.us, data.increment)
    # standardise the target too (increments are small): the solver and the init
    # see O(1)
    tscale = target[fit_ok].std(axis=0)
    tscale = np.where(tscale > 1e-12, tscale, 1.0)
    g = torch.Generator().manual_seed(seed)
    d, ny = phi.shape[1], data.ys.shape[1]
    dt = torch.float64

    def uniform(shape: tuple[int, ...], bound: float) -> torch.Tensor:
        return (torch.rand(shape, generator=g, dtype=dt) * 2 - 1) * bound

    # PyTorch's nn.Linear initialisation, drawn from our generator
    init = {
        "W1": uniform((width, d), d**-0.5),
        "b1": uniform((width,), d**-0.5),
        "W2": uniform((ny, width), width**-0.5),
        "b2": uniform((ny,), width**-0.5),
    }
    if linear_term:
        # start exactly at the least-squares linear model (the ARX of these
        # regressors): the output layer starts at zero, as in residual networks (any
        # offset of the network would be integrated by the increment form)
        a = np.hstack([phi[fit_ok], np.ones((int(fit_ok.sum()), 1))])
        theta, *_ = np.linalg.lstsq(a, target[fit_ok] / tscale, rcond=None)
        init["L"] = torch.tensor(theta[:-1].T.copy(), dtype=dt)
        init["W2"].zero_()
        init["b2"].copy_(torch.as_tensor(theta[-1], dtype=dt))
    else:
        init["L"] = torch.zeros((ny, d), dtype=dt)
    with np.errstate(all="ignore"):
        pred, _ = mlp({k: v.numpy() for k, v in init.items()}, phi[fit_ok])
        start_loss = float(np.mean((pred - target[fit_ok] / tscale) ** 2))
    return Start(phi, target, fit_ok, val_ok, tscale, init, start_loss, g)
