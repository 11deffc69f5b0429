"""The compiled free-run loops of :mod:`nlsysid.identify.narx_loops`."""

from __future__ import annotations

import numpy as np
import pytest

from nlsysid.data import Trajectory
from nlsysid.identify.arx import linear_free_run
from nlsysid.identify.n3arx import N3ARX, mlp_free_run
from nlsysid.identify.narx_loops import (
    linear_free_run_kernel,
    mlp_free_run_kernel,
    sensitivity_recursion_kernel,
)


def random_network(rng, n: int, ny: int, na: int, width: int) -> dict:
    nh = na * ny
    return {
        "y0": rng.normal(size=(na, ny)),
        "hidden_drive": rng.normal(size=(n, width)),
        "out_drive": 0.1 * rng.normal(size=(n, ny)),
        "w1y": rng.normal(size=(width, nh)) / np.sqrt(nh),
        "w2": 0.1 * rng.normal(size=(ny, width)) / np.sqrt(width),
        # pulls y(t) towards 0: the run stays bounded in level and increment form
        "ly": np.hstack([-0.3 * np.eye(ny), np.zeros((ny, nh - ny))])
        + 0.02 * rng.normal(size=(ny, nh)),
    }


def reference_run(net: dict, na: int, increment: bool) -> np.ndarray:
    """The docstring's recursion, one numpy expression per sample."""
    y0 = net["y0"]
    n, ny = net["out_drive"].shape[0], y0.shape[1]
    y = np.full((n, ny), np.nan)
    y[:na] = y0
    for t in range(na, n):
        hist = y[t - na : t][::-1].ravel()
        h = np.maximum(net["w1y"] @ hist + net["hidden_drive"][t], 0.0)
        y[t] = net["w2"] @ h + net["out_drive"][t] + net["ly"] @ hist
        if increment:
            y[t] += y[t - 1]
    return y


@pytest.mark.parametrize(
    ("ny", "na", "increment"),
    [(1, 1, True), (1, 3, False), (2, 2, True), (3, 1, False)],
)
def test_free_run_is_the_recursion(ny, na, increment):
    rng = np.random.default_rng(10 * ny + na)
    net = random_network(rng, 200, ny, na, width=7)
    mid, half = np.zeros(ny), np.full(ny, 1e6)
    y, k_fail = mlp_free_run(**net, na=na, increment=increment, mid=mid, half=half)
    assert k_fail is None
    np.testing.assert_allclose(
        y, reference_run(net, na, increment), rtol=1e-12, atol=1e-12
    )


def test_compiled_kernel_equals_the_interpreted_one_bit_for_bit():
    rng = np.random.default_rng(0)
    ny, na, n = 2, 3, 150
    net = random_network(rng, n, ny, na, width=5)
    outs = []
    for fn in (mlp_free_run_kernel, mlp_free_run_kernel.py_func):
        y = np.zeros((n, ny))
        y[:na] = net["y0"]
        hist = net["y0"][::-1].ravel().copy()
        k = fn(
            y, na, hist, net["hidden_drive"], net["out_drive"], net["w1y"],
            net["w2"], net["ly"], True, np.full(ny, -1e6), np.full(ny, 1e6),
        )  # fmt: skip
        outs.append((k, y))
    assert outs[0][0] == outs[1][0] == -1
    assert np.array_equal(outs[0][1], outs[1][1])

    m4 = rng.normal(size=(n, ny, na, ny)) * 0.3
    sens0 = rng.normal(size=(n, ny, 4))
    sens0[:na] = 0.0
    a, b = sens0.copy(), sens0.copy()
    sensitivity_recursion_kernel(a, m4, na)
    sensitivity_recursion_kernel.py_func(b, m4, na)
    assert np.array_equal(a, b)
    # and it is the recursion S(t) = D(t) + sum_i M_i(t) S(t-i)
    ref = sens0.copy()
    for t in range(na, n):
        for i in range(1, na + 1):
            ref[t] += m4[t, :, i - 1, :] @ ref[t - i]
    np.testing.assert_allclose(a, ref, rtol=1e-12, atol=1e-12)


def test_a_run_that_leaves_the_bound_stops_at_that_sample():
    # y(t) = 2 y(t-1): 1, 2, 4, ..., 64 inside (-100, 100); 128 at t = 7 is not
    n = 20
    net = {
        "y0": np.ones((1, 1)),
        "hidden_drive": np.zeros((n, 2)),
        "out_drive": np.zeros((n, 1)),
        "w1y": np.zeros((2, 1)),
        "w2": np.zeros((1, 2)),
        "ly": np.array([[2.0]]),
    }
    mid, half = np.zeros(1), np.full(1, 100.0)
    y, k_fail = mlp_free_run(**net, na=1, increment=False, mid=mid, half=half)
    assert k_fail == 7
    np.testing.assert_array_equal(y[:7, 0], 2.0 ** np.arange(7))
    # a non-finite drive stops the run where it enters
    net["ly"] = np.array([[0.5]])
    net["out_drive"][4, 0] = np.nan
    y, k_fail = mlp_free_run(**net, na=1, increment=False, mid=mid, half=half)
    assert k_fail == 4
    np.testing.assert_array_equal(y[:4, 0], 0.5 ** np.arange(4))


def test_a_fitted_models_free_run_is_its_one_step_map_fed_its_own_outputs():
    rng = np.random.default_rng(2)
    n = 90
    u = np.repeat(rng.uniform(-1.0, 1.0, size=(n // 5, 1)), 5, axis=0)
    y = np.zeros((n, 1))
    for k in range(1, n):
        y[k, 0] = 0.85 * y[k - 1, 0] + 0.3 * max(u[k - 1, 0], 0.0) ** 2
    traj = Trajectory(t=np.arange(n) * 0.5, u=u, y=y)
    m = N3ARX(na=2, nb=2, width=6, solver="lm", max_iter=5, random_state=0).fit(traj)
    sim = m.simulate(traj).y
    fed = traj.y.copy()
    for t in range(m.n_warmup_, n):
        fed[t] = m.predict_one_step(
            Trajectory(
                t=traj.t, u=traj.u, y=np.where(np.arange(n)[:, None] < t, fed, 0.0)
            )
        )[t]
    np.testing.assert_allclose(sim, fed, rtol=1e-10, atol=1e-12)


def siso_python_loop(y0, drive, a, na, lo, hi):
    """ARX's SISO free run before the loop was compiled (plain Python floats)."""
    n = drive.shape[0]
    hist = y0[::-1, 0].tolist()
    out = y0[:, 0].tolist()
    for t in range(na, n):
        v = float(drive[t, 0])
        for c, h in zip(a[0].tolist(), hist, strict=True):
            v += c * h
        if not lo < v < hi:
            return np.array(out), t
        out.append(v)
        hist.insert(0, v)
        hist.pop()
    return np.array(out), None


def stable_arx(rng, n: int, ny: int, na: int) -> tuple:
    # y(t) = drive + a hist with a contracting a: the run stays bounded
    a = np.hstack([0.5 * np.eye(ny)] + [np.zeros((ny, ny))] * (na - 1))
    a = a + 0.05 * rng.normal(size=(ny, na * ny))
    return rng.normal(size=(na, ny)), rng.normal(size=(n, ny)), a


@pytest.mark.parametrize("na", [1, 3])
def test_arx_free_run_equals_the_python_loop_it_replaces_bit_for_bit(na):
    rng = np.random.default_rng(na)
    y0, drive, a = stable_arx(rng, 300, 1, na)
    y, stop = linear_free_run(y0, drive, a, na, np.zeros(1), np.full(1, 1e6))
    ref, ref_stop = siso_python_loop(y0, drive, a, na, -1e6, 1e6)
    assert stop is None and ref_stop is None
    np.testing.assert_array_equal(y[:, 0], ref)


@pytest.mark.parametrize(("ny", "na"), [(2, 1), (3, 2)])
def test_arx_free_run_is_the_recursion_with_several_outputs(ny, na):
    rng = np.random.default_rng(ny * na)
    y0, drive, a = stable_arx(rng, 300, ny, na)
    y, stop = linear_free_run(y0, drive, a, na, np.zeros(ny), np.full(ny, 1e6))
    assert stop is None
    ref = np.empty_like(y)
    ref[:na] = y0
    for t in range(na, 300):
        ref[t] = drive[t] + a @ ref[t - na : t][::-1].ravel()
    np.testing.assert_allclose(y, ref, rtol=1e-12, atol=1e-12)
    again = linear_free_run_kernel.py_func
    y2 = np.empty_like(y)
    y2[:na] = y0
    hist = y0[::-1].ravel().copy()
    assert again(y2, na, hist, drive, a, np.full(ny, -1e6), np.full(ny, 1e6)) == -1
    np.testing.assert_array_equal(y, y2)  # compiled == interpreted, bit for bit


@pytest.mark.parametrize("ny", [1, 2])
def test_arx_free_run_stops_where_it_leaves_the_box_or_turns_nan(ny):
    rng = np.random.default_rng(5)
    y0, drive, _ = stable_arx(rng, 100, ny, 1)
    grow = 1.5 * np.eye(ny)  # unstable: |y| grows by half each sample
    y, stop = linear_free_run(y0, 0 * drive, grow, 1, np.zeros(ny), np.full(ny, 10.0))
    k = next(t for t in range(1, 100) if np.any(np.abs(y0[0] * 1.5**t) >= 10.0))
    assert stop == k
    np.testing.assert_allclose(y[1:k], y0[0] * 1.5 ** np.arange(1, k)[:, None])
    drive = drive.copy()
    drive[40, -1] = np.nan
    _, stop = linear_free_run(
        y0, drive, 0.5 * np.eye(ny), 1, np.zeros(ny), np.full(ny, 1e6)
    )
    assert stop == 40
