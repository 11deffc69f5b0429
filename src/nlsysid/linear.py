"""Jacobian linearisation at an operating point and the exact linear response.

``linearize(plant, x_op, u_op)`` gives ``(A, B, C, D)`` of
``d(dx)/dt = A dx + B du + f_op``, ``dy = C dx + D du`` with ``dx = x - x_op``,
``du = u - u_op``, where ``f_op = f(x_op, u_op)`` is the *affine term*: zero at an
equilibrium (the default, ``affine=False``, leaves it out), needed when the point is not a
steady state, e.g. the start of a region of an unstable trajectory (paper Eqs. 6-7) or a
start-up state.

``linear_response`` simulates the model under zero-order hold exactly (matrix exponential of
the augmented matrix per distinct step), in deviation form, and returns absolute values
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
    """A linearisation ``(A, B, C, D)`` about ``(x_op, u_op)`` with ``y_op = C x_op``.

    Parameters
    ----------
    A, B, C, D : ndarray
        ``(n_x, n_x)``, ``(n_x, n_u)``, ``(n_y, n_x)``, ``(n_y, n_u)``.
    x_op, u_op : ndarray
        The linearisation point.
    f_op : ndarray or None
        The affine term ``f(x_op, u_op)`` (``(n_x,)``); None means zero (``x_op`` is an
        equilibrium under ``u_op``).
    """

    A: NDArray
    B: NDArray
    C: NDArray
    D: NDArray
    x_op: NDArray
    u_op: NDArray
    f_op: NDArray | None = None

    @property
    def y_op(self) -> NDArray:
        return self.C @ self.x_op

    @property
    def eigenvalues(self) -> NDArray:
        return np.linalg.eigvals(self.A)

    @property
    def is_affine(self) -> bool:
        """True when the model carries a non-zero affine term."""
        return self.f_op is not None and bool(np.any(self.f_op != 0))

    def discretize(self, h: float) -> tuple[NDArray, NDArray]:
        """Exact ZOH discretisation ``(Ad, Bd)`` for the step ``h``."""
        ad, bd, _ = self.discretize_affine(h)
        return ad, bd

    def discretize_affine(self, h: float) -> tuple[NDArray, NDArray, NDArray]:
        """Exact ZOH discretisation ``(Ad, Bd, cd)`` with the affine term.

        ``dx[k+1] = Ad dx[k] + Bd du[k] + cd`` with ``Ad = e^{Ah}``,
        ``Bd = int_0^h e^{As} ds B`` and ``cd = int_0^h e^{As} ds f_op``; all three come
        from one exponential of the augmented matrix ``[[A, B, f_op], [0, 0, 0]]``, which
        stays exact when ``A`` is singular (integrators, marginal plants).
        """
        n, m = self.B.shape
        big = np.zeros((n + m + 1, n + m + 1))
        big[:n, :n] = self.A * h
        big[:n, n : n + m] = self.B * h
        if self.f_op is not None:
            big[:n, n + m] = np.asarray(self.f_op, dtype=float) * h
        e = expm(big)
        return e[:n, :n], e[:n, n : n + m], e[:n, n + m]


def linearize(
    plant: Plant, x_op: ArrayLike, u_op: ArrayLike, *, affine: bool = False
) -> LinearModel:
    """Jacobian linearisation of ``plant`` at ``(x_op, u_op)`` (analytic Jacobian).

    Parameters
    ----------
    plant : Plant
        The plant.
    x_op, u_op : array_like
        The linearisation point.
    affine : bool
        Keep the affine term ``f(x_op, u_op)`` (the first-order Taylor expansion about a
        point that is not an equilibrium); default False (the point is taken to be a
        steady state and the term is dropped).
    """
    x_op = np.asarray(x_op, dtype=float)
    u_op = np.atleast_1d(np.asarray(u_op, dtype=float))
    a, b = plant.jacobian(x_op, u_op)
    c = plant.output_matrix()
    d = np.zeros((c.shape[0], b.shape[1]))
    f_op = np.asarray(plant.rhs(0.0, x_op, u_op), dtype=float) if affine else None
    return LinearModel(
        A=np.asarray(a, dtype=float),
        B=np.asarray(b, dtype=float),
        C=c,
        D=d,
        x_op=x_op,
        u_op=u_op,
        f_op=f_op,
    )


def _step_key(h: float) -> float:
    # relative rounding (12 significant digits): the float jitter of a uniform grid
    # (0.01 vs 0.009999999999999787) shares one exponential, while genuinely different
    # steps of a non-uniform grid, however small, never do
    return float(f"{h:.12e}")


def linear_response(
    lin: LinearModel, t: ArrayLike, u: ArrayLike, x0: ArrayLike | None = None
) -> Trajectory:
    """Response of the linear model under ZOH input ``u`` from ``x0`` (default ``x_op``).

    Exact on the grid for any sample spacing (one matrix exponential per distinct step),
    including the affine term ``f_op`` when the model has one.

    Parameters
    ----------
    lin : LinearModel
        The model.
    t : array_like (N,)
        Sample times (strictly increasing; need not be uniform).
    u : array_like (N,) or (N, n_u)
        Inputs; ``u[k]`` acts on ``[t[k], t[k+1])``.
    x0 : array_like, optional
        Absolute initial state; default ``x_op``.

    Returns
    -------
    Trajectory
        Absolute states and outputs; ``allow_nonfinite`` is set if the response overflows
        (an unstable linearisation over a long horizon).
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
    cache: dict[float, tuple[NDArray, NDArray, NDArray]] = {}
    with np.errstate(all="ignore"):
        for k, h in enumerate(hs):
            key = _step_key(float(h))
            if key not in cache:
                cache[key] = lin.discretize_affine(float(h))
            ad, bd, cd = cache[key]
            dx[k + 1] = ad @ dx[k] + bd @ du[k] + cd
        x = dx + lin.x_op
        y = x @ lin.C.T + du @ lin.D.T
        ok = bool(np.all(np.isfinite(x)))
    return Trajectory(t=t, u=u, x=x, y=y, name="linear", allow_nonfinite=not ok)
