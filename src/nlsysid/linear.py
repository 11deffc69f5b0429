"""Jacobian linearisation at an operating point and the exact linear response.

``linearize(plant, x_op, u_op)`` gives ``(A, B, C, D)`` of
``d(dx)/dt = A dx + B du``, ``dy = C dx + D du`` with ``dx = x - x_op``, ``du = u - u_op``.
``linear_response`` simulates it under zero-order hold exactly (matrix exponential of the
augmented matrix per distinct step), in deviation form, and returns absolute values
``y_lin = y_op + C dx + D du`` (paper §2, "Jacobian linearization").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm

from nlsysid.data import Trajectory

if TYPE_CHECKING:
    from nlsysid.plants.base import Plant


@dataclass(frozen=True)
class LinearModel:
    """A linearisation ``(A, B, C, D)`` about ``(x_op, u_op)`` with ``y_op = C x_op``."""

    A: NDArray
    B: NDArray
    C: NDArray
    D: NDArray
    x_op: NDArray
    u_op: NDArray

    @property
    def y_op(self) -> NDArray:
        return self.C @ self.x_op

    @property
    def eigenvalues(self) -> NDArray:
        return np.linalg.eigvals(self.A)

    def discretize(self, h: float) -> tuple[NDArray, NDArray]:
        """Exact ZOH discretisation ``(Ad, Bd)`` for the step ``h``."""
        n, m = self.B.shape
        big = np.zeros((n + m, n + m))
        big[:n, :n] = self.A * h
        big[:n, n:] = self.B * h
        e = expm(big)
        return e[:n, :n], e[:n, n:]


def linearize(plant: Plant, x_op: ArrayLike, u_op: ArrayLike) -> LinearModel:
    """Jacobian linearisation of ``plant`` at ``(x_op, u_op)`` (analytic Jacobian)."""
    x_op = np.asarray(x_op, dtype=float)
    u_op = np.atleast_1d(np.asarray(u_op, dtype=float))
    a, b = plant.jacobian(x_op, u_op)
    c = plant.output_matrix()
    d = np.zeros((c.shape[0], b.shape[1]))
    return LinearModel(A=a, B=b, C=c, D=d, x_op=x_op, u_op=u_op)


def linear_response(
    lin: LinearModel, t: ArrayLike, u: ArrayLike, x0: ArrayLike | None = None
) -> Trajectory:
    """Response of the linear model under ZOH input ``u`` from ``x0`` (default ``x_op``).

    Exact on the grid for any sample spacing (one matrix exponential per distinct step).
    """
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    if u.ndim == 1:
        u = u[:, None]
    x0 = lin.x_op if x0 is None else np.asarray(x0, dtype=float)
    du = u - lin.u_op
    dx = np.empty((t.size, lin.A.shape[0]))
    dx[0] = x0 - lin.x_op
    hs = np.diff(t)
    cache: dict[float, tuple[NDArray, NDArray]] = {}
    for k, h in enumerate(hs):
        key = round(float(h), 12)
        if key not in cache:
            cache[key] = lin.discretize(float(h))
        ad, bd = cache[key]
        dx[k + 1] = ad @ dx[k] + bd @ du[k]
    x = dx + lin.x_op
    y = x @ lin.C.T + du @ lin.D.T
    with np.errstate(all="ignore"):
        ok = np.all(np.isfinite(x))
    return Trajectory(t=t, u=u, x=x, y=y, name="linear", allow_nonfinite=not ok)
