"""Jacobian linearisation and the exact zero-order-hold linear response (nlsysid.linear)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from canm_plants import LinearSecondOrder
from scipy.integrate import solve_ivp

from nlsysid import plants
from nlsysid.linear import LinearModel, linear_response, linearize


def _nonuniform_grid(rng: np.random.Generator, n: int = 60, t_end: float = 12.0):
    steps = rng.uniform(0.02, 0.5, size=n)  # steps spanning a factor 25
    return np.concatenate([[0.0], np.cumsum(steps)]) * t_end / steps.sum()


def test_first_order_matches_closed_form(first_order):
    t = np.arange(0, 20.0 + 1e-9, 0.1)
    u = np.where(t < 5.0, 1.0, -0.5)[:, None]
    lin = linearize(first_order, [0.0], [0.0])
    y = linear_response(lin, t, u, x0=[0.3]).y[:, 0]
    np.testing.assert_allclose(y, first_order.exact(t, u, 0.3), rtol=0, atol=1e-13)


def test_exact_on_a_nonuniform_grid(first_order):
    rng = np.random.default_rng(7)
    t = _nonuniform_grid(rng)
    u = rng.uniform(-1, 1, size=(t.size, 1))
    # an equilibrium (b u_op = a x_op), so no affine term is needed
    u_op = 0.4
    lin = linearize(first_order, [first_order.b * u_op / first_order.a], [u_op])
    y = linear_response(lin, t, u, x0=[-0.4]).y[:, 0]
    np.testing.assert_allclose(y, first_order.exact(t, u, -0.4), rtol=0, atol=1e-13)


def test_affine_term_is_exact_away_from_equilibrium(first_order):
    # (0.7, 0.2) is no steady state: with the affine term the expansion of a linear plant
    # is the plant itself, so the response is the closed form from any point
    rng = np.random.default_rng(3)
    t = _nonuniform_grid(rng, n=40)
    u = rng.uniform(-1, 1, size=(t.size, 1))
    lin = linearize(first_order, [0.7], [0.2], affine=True)
    assert lin.is_affine
    np.testing.assert_allclose(
        lin.f_op, first_order.rhs(0.0, np.array([0.7]), np.array([0.2]))
    )
    y = linear_response(lin, t, u, x0=[0.0]).y[:, 0]
    np.testing.assert_allclose(y, first_order.exact(t, u, 0.0), rtol=0, atol=1e-13)
    # without it the same model is off by the drift it leaves out
    y0 = linear_response(linearize(first_order, [0.7], [0.2]), t, u, x0=[0.0]).y[:, 0]
    assert np.max(np.abs(y0 - first_order.exact(t, u, 0.0))) > 0.1


def test_affine_second_order_matches_ode():
    plant = LinearSecondOrder()
    rng = np.random.default_rng(11)
    t = _nonuniform_grid(rng, n=50, t_end=10.0)
    u = rng.uniform(-1, 1, size=(t.size, 1))
    lin = linearize(plant, [1.3, -0.4], [0.5], affine=True)
    y = linear_response(lin, t, u, x0=plant.x0).y[:, 0]
    x = np.empty((t.size, 2))
    x[0] = plant.x0
    for k in range(t.size - 1):
        sol = solve_ivp(
            lambda tt, xx, uk=u[k]: plant.rhs(tt, xx, uk),
            (t[k], t[k + 1]),
            x[k],
            rtol=1e-12,
            atol=1e-14,
        )
        x[k + 1] = sol.y[:, -1]
    np.testing.assert_allclose(y, x[:, 0], rtol=0, atol=1e-9)


def test_integrator_discretisation_is_exact():
    # A singular (pure integrator): the augmented exponential still gives Bd = B h, cd = f h
    lin = LinearModel(
        A=np.zeros((1, 1)),
        B=np.array([[2.0]]),
        C=np.eye(1),
        D=np.zeros((1, 1)),
        x_op=np.zeros(1),
        u_op=np.zeros(1),
        f_op=np.array([0.5]),
    )
    ad, bd, cd = lin.discretize_affine(0.3)
    assert ad[0, 0] == pytest.approx(1.0)
    assert bd[0, 0] == pytest.approx(0.6)
    assert cd[0] == pytest.approx(0.15)
    ad2, bd2 = lin.discretize(0.3)  # the two-value form callers already use
    assert np.allclose(ad2, ad) and np.allclose(bd2, bd)


def test_default_linearize_unchanged(first_order):
    lin = linearize(first_order, [0.7], [0.2])
    assert lin.f_op is None and not lin.is_affine
    np.testing.assert_allclose(lin.A, [[-first_order.a]])
    np.testing.assert_allclose(lin.B, [[first_order.b]])
    np.testing.assert_allclose(lin.y_op, [0.7])
    ad, bd = lin.discretize(0.1)
    e = math.exp(-0.1 * first_order.a)
    assert ad[0, 0] == pytest.approx(e)
    assert bd[0, 0] == pytest.approx(first_order.b / first_order.a * (1 - e))


def test_linearisation_matches_jacobian_of_a_paper_plant():
    plant = plants.get("cstr")
    xs = plant.steady_state(plant.u_nom)
    lin = linearize(plant, xs, plant.u_nom, affine=True)
    a, b = plant.jacobian(xs, plant.u_nom)
    np.testing.assert_allclose(lin.A, a)
    np.testing.assert_allclose(lin.B, b)
    # at a steady state the affine term is zero to solver precision
    assert np.max(np.abs(lin.f_op) / plant.scale) < 1e-8


def test_unstable_overflow_is_flagged_not_raised():
    lin = LinearModel(
        A=np.array([[5.0]]),
        B=np.array([[1.0]]),
        C=np.eye(1),
        D=np.zeros((1, 1)),
        x_op=np.zeros(1),
        u_op=np.zeros(1),
    )
    t = np.linspace(0, 400, 401)
    traj = linear_response(lin, t, np.ones((t.size, 1)), x0=[1.0])
    assert traj.allow_nonfinite
    assert not np.all(np.isfinite(traj.y))
