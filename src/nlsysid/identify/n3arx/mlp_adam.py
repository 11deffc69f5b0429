"""One Adam step of N3ARX's series-parallel training without autograd's bookkeeping.

N3ARX trains a one-hidden-layer ReLU network with a linear term (paper §3.3, Eq. 27),

.. math::

    \\hat y = W_2\\,\\mathrm{ReLU}(W_1 x + b_1) + b_2 + L x,

on the one-step MSE plus the L2 penalty ``0.5 wd (|W_1|^2 + |W_2|^2)``, by mini-batch Adam.
On a record of a few hundred samples a batch is a handful of tiny matrix products, and
autograd's graph, the backward engine and ``torch.optim.Adam.step``'s Python wrapper cost
more than the arithmetic. This module does the same steps with plain torch operations
(N3ARX runs them under ``torch.inference_mode``, which also skips autograd's dispatch):

* :func:`loss_and_grads` writes the backward pass out. Every product is the one torch's own
  derivative formulas evaluate (``mm_mat2_backward`` of a transposed weight is
  ``grad.T @ input``; ReLU's backward is ``threshold_backward``), or one that rounds to
  the same number (the mean's and the square's backward give ``(1 / n) (2 r)``, here
  ``r (2 / n)``), so the gradients equal autograd's bit for bit
  (``tests/test_mlp_adam.py``);
* :class:`FusedAdam` calls the kernel that ``torch.optim.Adam(fused=True)`` calls
  (``torch._fused_adam_``, with a float32 step counter as that class keeps), so the
  update is also the same bit for bit.

The training trajectory, and every fitted model, is therefore that of the autograd loop it
replaces; the test checks this over whole epochs.
"""

from __future__ import annotations

from typing import Any

import torch

#: Adam's defaults, as ``torch.optim.Adam`` has them
BETAS = (0.9, 0.999)
EPS = 1e-8


def forward(w: list[Any], x: Any) -> Any:
    """Network output for regressors ``x`` (batch x d); ``w`` = [W1, b1, W2, b2, L]."""
    w1, b1, w2, b2, lin = w
    return (x @ w1.T + b1).relu() @ w2.T + b2 + x @ lin.T


def loss_and_grads(
    w: list[Any], x: Any, y: Any, weight_decay: float, n_trained: int
) -> tuple[Any, list[Any]]:
    """One-step MSE of a batch and the gradients of MSE + L2 penalty.

    Parameters
    ----------
    w : list of Tensor
        ``[W1, b1, W2, b2, L]`` (float64).
    x, y : Tensor
        Regressors (batch x d) and standardised targets (batch x n_y).
    weight_decay : float
        ``wd`` of the penalty ``0.5 wd (|W1|^2 + |W2|^2)``.
    n_trained : int
        4 (the network) or 5 (also the linear term ``L``).

    Returns
    -------
    mse : Tensor
        The batch's MSE (0-d; the penalty excluded).
    grads : list of Tensor
        Gradients of the first ``n_trained`` entries of ``w``.
    """
    w1, b1, w2, b2, lin = w
    h = (x @ w1.T + b1).relu()
    r = h @ w2.T + b2 + x @ lin.T - y
    mse = torch.mean(r**2)
    # MeanBackward then PowBackward give (1 / n) * (2 r); r * (2 / n) is the same
    # product of the same two exact doublings, so it rounds to the same number
    g_r = r * (2.0 / r.numel())
    # ReLU's backward, as autograd calls it (zero where the output is <= 0)
    g_z = torch.ops.aten.threshold_backward(g_r @ w2, h, 0)
    g_w1, g_w2 = g_z.T @ x, g_r.T @ h
    if weight_decay:
        # d/dW of c * sum(W * W): autograd adds the two factors' terms c W + c W,
        # which is exactly W * (2 c) (doublings are exact), then the MSE's term
        # (addition commutes, so the order of that sum is immaterial)
        two_c = 2.0 * (0.5 * weight_decay)
        g_w1 = g_w1 + w1 * two_c
        g_w2 = g_w2 + w2 * two_c
    grads = [g_w1, g_z.sum(0), g_w2, g_r.sum(0)]
    if n_trained == 5:
        grads.append(g_r.T @ x)
    return mse, grads


class FusedAdam:
    """``torch.optim.Adam(params, lr, fused=True)`` without its Python wrapper.

    Parameters
    ----------
    params : list of Tensor
        Updated in place (they need no ``requires_grad``).
    """

    def __init__(self, params: list[Any]) -> None:
        self.params = params
        self.exp_avg = [torch.zeros_like(p) for p in params]
        self.exp_avg_sq = [torch.zeros_like(p) for p in params]
        # the fused kernel's step counter: a float32 scalar, as torch.optim.Adam keeps
        # one per parameter for fused=True; the kernel only reads it, and all of them
        # always hold the same count, so one shared tensor stands for all
        self.step_count = torch.zeros((), dtype=torch.float32)
        self._steps = [self.step_count] * len(params)

    def step(self, grads: list[Any], lr: float) -> None:
        """One Adam update with learning rate ``lr``."""
        self.step_count.add_(1)
        torch._fused_adam_(
            self.params,
            grads,
            self.exp_avg,
            self.exp_avg_sq,
            [],
            self._steps,
            lr=lr,
            beta1=BETAS[0],
            beta2=BETAS[1],
            weight_decay=0.0,
            eps=EPS,
            amsgrad=False,
            maximize=False,
        )
