"""The hand-written Adam step of N3ARX's training equals autograd + torch.optim.Adam."""

from __future__ import annotations

import pytest

from nlsysid.identify.n3arx import mlp_adam

torch = pytest.importorskip("torch")

DT = torch.float64


def _weights(g: torch.Generator, d: int, width: int, ny: int) -> list[torch.Tensor]:
    shapes = [(width, d), (width,), (ny, width), (ny,), (ny, d)]
    return [torch.randn(s, generator=g, dtype=DT) * 0.5 for s in shapes]


def _autograd(
    w: list[torch.Tensor], x: torch.Tensor, y: torch.Tensor, wd: float, n_trained: int
) -> tuple[torch.Tensor, list[torch.Tensor]]:
    """The loss N3ARX trained before: autograd through the network and the penalty."""
    p = [t.clone().requires_grad_(i < n_trained) for i, t in enumerate(w)]
    w1, b1, w2, b2, lin = p
    mse = torch.mean((torch.relu(x @ w1.T + b1) @ w2.T + b2 + x @ lin.T - y) ** 2)
    loss = mse
    if wd:
        loss = mse + 0.5 * wd * (torch.sum(w1 * w1) + torch.sum(w2 * w2))
    loss.backward()
    return mse.detach(), [t.grad for t in p[:n_trained]]


@pytest.mark.parametrize(
    ("d", "width", "ny", "batch", "wd", "n_trained"),
    [
        (2, 8, 1, 128, 1e-3, 5),
        (6, 16, 2, 128, 1e-3, 5),
        (9, 32, 3, 37, 1e-3, 5),  # a last, partial batch
        (6, 32, 1, 128, 0.0, 5),
        (4, 16, 2, 128, 1e-2, 4),  # no linear term
    ],
)
def test_gradients_equal_autograd_bit_for_bit(d, width, ny, batch, wd, n_trained):
    g = torch.Generator().manual_seed(d * 100 + width)
    w = _weights(g, d, width, ny)
    x = torch.randn(batch, d, generator=g, dtype=DT)
    y = torch.randn(batch, ny, generator=g, dtype=DT)
    mse, grads = mlp_adam.loss_and_grads(w, x, y, wd, n_trained)
    mse_ref, grads_ref = _autograd(w, x, y, wd, n_trained)
    assert torch.equal(mse, mse_ref)
    assert len(grads) == n_trained
    for got, ref in zip(grads, grads_ref, strict=True):
        assert torch.equal(got, ref)
    # some hidden units are inactive, so the ReLU's backward is exercised
    assert ((x @ w[0].T + w[1]) <= 0).any()
    # and forward is the network the loss scores
    r = mlp_adam.forward(w, x) - y
    assert torch.equal(torch.mean(r**2), mse)


def test_training_epochs_equal_autograd_and_torch_adam_bit_for_bit():
    """Epochs of shuffled mini-batches with a changing learning rate: the same weights as
    autograd + ``torch.optim.Adam(fused=True)``, the loop N3ARX ran before."""
    g = torch.Generator().manual_seed(7)
    d, width, ny, n, bs, wd = 6, 16, 2, 300, 64, 1e-3
    x = torch.randn(n, d, generator=g, dtype=DT)
    y = torch.sin(x[:, :ny]) + 0.1 * torch.randn(n, ny, generator=g, dtype=DT)
    start = _weights(g, d, width, ny)

    ref = [t.clone().requires_grad_() for t in start]
    opt = torch.optim.Adam(ref, lr=1e-2, fused=True)
    ours = [t.clone() for t in start]
    adam = mlp_adam.FusedAdam(ours)
    g_ref, g_ours = torch.Generator().manual_seed(3), torch.Generator().manual_seed(3)
    for epoch in range(6):
        lr = 1e-2 / (1 + epoch)
        for group in opt.param_groups:
            group["lr"] = lr
        perm_ref, perm = (
            torch.randperm(n, generator=g_ref),
            torch.randperm(n, generator=g_ours),
        )
        x_ep, y_ep = x[perm], y[perm]
        for i in range(0, n, bs):
            idx = perm_ref[i : i + bs]
            w1, b1, w2, b2, lin = ref
            out = torch.relu(x[idx] @ w1.T + b1) @ w2.T + b2 + x[idx] @ lin.T
            loss = torch.mean((out - y[idx]) ** 2)
            loss = loss + 0.5 * wd * (torch.sum(w1 * w1) + torch.sum(w2 * w2))
            opt.zero_grad()
            loss.backward()
            opt.step()
            _, grads = mlp_adam.loss_and_grads(
                ours, x_ep[i : i + bs], y_ep[i : i + bs], wd, 5
            )
            adam.step(grads, lr)
    moved = max(float((a - b).abs().max()) for a, b in zip(ours, start, strict=True))
    assert moved > 1e-2  # the weights did train
    for a, b in zip(ours, ref, strict=True):
        assert torch.equal(a, b.detach())


def test_adam_leaves_untrained_parameters_alone():
    g = torch.Generator().manual_seed(1)
    w = _weights(g, 3, 8, 1)
    lin0 = w[4].clone()
    adam = mlp_adam.FusedAdam(w[:4])
    x = torch.randn(50, 3, generator=g, dtype=DT)
    y = torch.randn(50, 1, generator=g, dtype=DT)
    for _ in range(3):
        _, grads = mlp_adam.loss_and_grads(w, x, y, 1e-3, 4)
        adam.step(grads, 1e-2)
    assert torch.equal(w[4], lin0)
    assert not torch.equal(w[0], _weights(torch.Generator().manual_seed(1), 3, 8, 1)[0])
