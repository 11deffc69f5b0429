"""Simulation under zero-order hold: exactness, the grid, failures and bad input."""

from __future__ import annotations

import importlib
import math
import re
import warnings
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import ArrayLike, NDArray

from nlsysid import PRBS, Step, plants
from nlsysid.data import TrajectoryError
from nlsysid.plants import (
    PAPER_PLANTS,
    REGISTRY,
    InputRangeError,
    InputRangeWarning,
    Plant,
    param,
)
from nlsysid.plants.heat_exchanger import TemperatureCrossError
from nlsysid.simulate import (
    SimulationError,
    integrate_zoh,
    simulate,
    simulate_excitation,
    switch_segments,
    time_grid,
)

ALL = plants.names()
#: the module (``nlsysid.simulate`` as an attribute is the function)
sim = importlib.import_module("nlsysid.simulate")

# ---------------------------------------------------------------------------- test plant


@dataclass(frozen=True, kw_only=True)
class BlowUp(Plant):
    """``dx/dt = k x^2 - u``: stable at ``-sqrt(u/k)``; from ``x0 > sqrt(u/k)`` it blows up
    in finite time (at ``t* = atanh(sqrt(u/k)/x0) / sqrt(k u)``)."""

    name: ClassVar[str] = "test_blowup"
    state_names: ClassVar[tuple[str, ...]] = ("x",)
    state_units: ClassVar[tuple[str, ...]] = ("-",)
    input_names: ClassVar[tuple[str, ...]] = ("u",)
    input_units: ClassVar[tuple[str, ...]] = ("-",)
    output_states: ClassVar[tuple[int, ...]] = (0,)
    time_unit: ClassVar[str] = "s"

    k: float = param(1.0, unit="1/s", provenance="chosen", bounds=(0, math.inf))
    x0: tuple[float, ...] = (0.0,)
    u_init: tuple[float, ...] = (1.0,)
    u_nom: tuple[float, ...] = (1.0,)
    prbs_range: tuple[float, float] = (0.5, 2.0)
    u_bounds: tuple[float, float] = (0.0, 10.0)
    dt: float = 0.01
    horizon: float = 2.0
    prbs_period: float = 0.5

    def rhs(self, t: float, x: NDArray, u: NDArray) -> NDArray:
        return np.array([self.k * x[0] ** 2 - u[0]])

    def jacobian(self, x: ArrayLike, u: ArrayLike) -> tuple[NDArray, NDArray]:
        return np.array([[2.0 * self.k * float(x[0])]]), np.array([[-1.0]])


# not registered: registry-wide tests elsewhere would find no steady state from x0 > 1
REGISTRY.pop(BlowUp.name)


def constant(plant: Plant, t: NDArray, value: float | None = None) -> NDArray:
    v = plant.u_nom if value is None else [value] * plant.n_inputs
    return np.tile(np.asarray(v, dtype=float), (t.size, 1))


@pytest.fixture
def no_integration(monkeypatch):
    """Fail the test if the integrator is reached (so an error came before any work)."""

    def forbidden(*args, **kwargs):
        raise AssertionError("the integrator ran before the input was rejected")

    monkeypatch.setattr(sim, "integrate_zoh", forbidden)


# ---------------------------------------------------------------------------- ZOH exactness


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    ratio=st.floats(1.3, 9.7).filter(lambda r: abs(r - round(r)) > 0.05),
    a=st.floats(0.05, 5.0),
    b=st.floats(-3.0, 3.0),
    x0=st.floats(-2.0, 2.0),
)
def test_zoh_is_exact_for_a_first_order_plant_under_prbs(seed, ratio, a, b, x0):
    """Clock period not a multiple of dt: switches at irregular sample distances."""
    p = plants.get("test_first_order", a=a, b=b)
    t = np.arange(201) * 0.1
    u = PRBS(clock_period=ratio * 0.1).sample(
        t, plant=p, rng=np.random.default_rng(seed)
    )
    traj = simulate(p, t, u, x0=[x0], rtol=1e-12, atol=1e-14)
    exact = p.exact(t, u, x0)
    np.testing.assert_allclose(traj.x[:, 0], exact, rtol=0, atol=1e-9)
    np.testing.assert_allclose(traj.y[:, 0], exact, rtol=0, atol=1e-9)


def test_zoh_exactness_with_several_switches(first_order):
    t = np.arange(301) * 0.1
    u = PRBS(clock_period=0.37).sample(
        t, plant=first_order, rng=np.random.default_rng(5)
    )
    idx = np.flatnonzero(np.diff(u[:, 0]) != 0) + 1
    assert idx.size >= 10
    assert np.unique(np.diff(idx)).size >= 3  # switches at irregular distances
    traj = simulate(first_order, t, u, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(
        traj.x[:, 0], first_order.exact(t, u, 0.0), atol=1e-9, rtol=0
    )
    # a looser solver is less exact: the test can tell the difference
    loose = simulate(first_order, t, u, rtol=1e-3, atol=1e-3)
    assert np.abs(loose.x[:, 0] - first_order.exact(t, u, 0.0)).max() > 1e-9


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_zoh_is_exact_on_a_non_uniform_grid(seed):
    """Random sample spacing and random switches: the hold is per interval of ``t``."""
    r = np.random.default_rng(seed)
    p = plants.get("test_first_order")
    t = np.concatenate([[0.0], np.cumsum(r.uniform(0.01, 0.5, 150))])
    levels = r.uniform(-1.0, 1.0, 20)
    u = levels[np.sort(r.integers(0, 20, t.size))][:, None]
    traj = simulate(p, t, u, x0=[0.3], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(traj.x[:, 0], p.exact(t, u, 0.3), atol=1e-9, rtol=0)


# ---------------------------------------------------------------------------- the grid


@pytest.mark.parametrize("name", ALL)
def test_returns_exactly_the_grid(name):
    p = plants.get(name)
    t = time_grid(p)[:60]
    u = constant(p, t)
    traj = simulate(p, t, u)
    np.testing.assert_array_equal(traj.t, t)
    assert traj.x.shape == (t.size, p.n_states)
    assert traj.y.shape == (t.size, p.n_outputs)
    assert traj.u.shape == (t.size, p.n_inputs)
    np.testing.assert_allclose(traj.x[0], p.x0, rtol=1e-14, atol=0)
    np.testing.assert_array_equal(traj.y, p.output(traj.x))
    assert np.all(np.isfinite(traj.x))
    assert traj.name == name


@pytest.mark.parametrize("name", ALL)
def test_the_steady_state_stays_put(name):
    p = plants.get(name)
    u0 = np.asarray(p.u_nom, dtype=float)
    x_ss = p.steady_state(u0)
    t = time_grid(p)
    traj = simulate(p, t, constant(p, t), x0=x_ss)
    assert np.all(np.abs(traj.x - x_ss) <= 1e-6 * p.scale), np.abs(traj.x - x_ss).max(0)


def test_one_sample_grid_returns_the_initial_state(first_order):
    traj = simulate(first_order, [0.0], [[1.0]], x0=[0.25])
    assert traj.x.shape == (1, 1) and traj.x[0, 0] == 0.25


def test_grid_need_not_start_at_zero(first_order):
    t = 7.0 + np.arange(50) * 0.1
    u = np.ones((50, 1))
    traj = simulate(first_order, t, u, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(traj.x[:, 0], first_order.exact(t, u, 0.0), atol=1e-9)


def test_coarse_and_fine_grids_agree_for_a_step(first_order):
    coarse = np.arange(41) * 0.5
    fine = np.arange(401) * 0.05
    step = Step(t_step=3.5)
    a = simulate(first_order, coarse, step.sample(coarse, plant=first_order))
    b = simulate(first_order, fine, step.sample(fine, plant=first_order))
    np.testing.assert_allclose(b.y[::10], a.y, rtol=1e-7, atol=1e-9)
    np.testing.assert_array_equal(b.t[::10].round(12), a.t.round(12))


@pytest.mark.parametrize("name", PAPER_PLANTS)
def test_sample_time_independence_under_a_step(name):
    """The per-plant dt only samples the response: dt and dt/2 give the same y."""
    p = plants.get(name)
    t = time_grid(p)
    t2 = time_grid(p, dt=p.dt / 2)
    assert t2.size == 2 * t.size - 1
    step = Step(t_step=t[t.size // 10])
    a = simulate(p, t, step.sample(t, plant=p))
    b = simulate(p, t2, step.sample(t2, plant=p))
    ys = np.abs(a.y).max()
    np.testing.assert_allclose(b.y[::2], a.y, rtol=1e-6, atol=1e-6 * ys)
    # the horizon covers the step response: within 2 % of the step's size at the end
    y_ss = p.output(p.steady_state(p.u_nom))
    size = max(np.abs(y_ss - a.y[0]).max(), 1e-3 * np.abs(y_ss).max())
    assert np.all(np.abs(a.y[-1] - y_ss) <= 0.02 * size)


@pytest.mark.parametrize("name", PAPER_PLANTS)
def test_sample_time_independence_under_prbs(name):
    """The same PRBS (clock a multiple of dt) on dt and dt/2 gives the same y."""
    p = plants.get(name)
    t = time_grid(p)
    t2 = time_grid(p, dt=p.dt / 2)
    exc = PRBS()
    ua = exc.sample(t, plant=p, rng=np.random.default_rng(4))
    ub = exc.sample(t2, plant=p, rng=np.random.default_rng(4))
    np.testing.assert_array_equal(ub[::2], ua)
    a = simulate(p, t, ua)
    b = simulate(p, t2, ub)
    np.testing.assert_allclose(b.y[::2], a.y, rtol=1e-6, atol=1e-6 * np.abs(a.y).max())


def test_simulate_excitation_uses_the_plant_grid():
    p = plants.get("cstr")
    traj = simulate_excitation(p, PRBS(), rng=np.random.default_rng(0))
    np.testing.assert_array_equal(traj.t, time_grid(p))
    assert traj.meta == {"plant": "cstr", "excitation": "prbs"}
    again = simulate_excitation(p, PRBS(), rng=np.random.default_rng(0))
    np.testing.assert_array_equal(traj.y, again.y)
    short = simulate_excitation(p, Step(), horizon=1.0, dt=0.05)
    np.testing.assert_allclose(short.t, np.arange(21) * 0.05)


def test_switch_segments():
    u = np.array([[1.0], [1.0], [2.0], [2.0], [2.0], [1.0]])
    assert switch_segments(u) == [(0, 2), (2, 5), (5, 6)]
    assert switch_segments(np.ones((4, 1))) == [(0, 4)]
    assert switch_segments(np.zeros((0, 1))) == []


# ---------------------------------------------------------------------------- failures

FAIL_MSG = re.compile(r"t=(?P<t>[-+0-9.e]+) with x=\[(?P<x>[^\]]*)\]")


def parse_failure(msg: str) -> tuple[float, np.ndarray]:
    m = FAIL_MSG.search(msg)
    assert m, f"the message names no time and state: {msg}"
    return float(m["t"]), np.array(m["x"].split(), dtype=float)


@pytest.mark.timeout(60)
@pytest.mark.parametrize("method", ["LSODA", "BDF", "Radau", "RK45"])
def test_finite_time_blow_up_raises_naming_plant_time_and_state(method):
    p = BlowUp()
    t = np.arange(201) * 0.01
    t_star = math.atanh(1.0 / 2.0)  # x0 = 2, u = k = 1
    with pytest.raises(SimulationError, match="test_blowup") as info:
        simulate(p, t, constant(p, t), x0=[2.0], method=method)
    t_fail, x_fail = parse_failure(str(info.value))
    assert t_star - 0.02 <= t_fail <= t_star + 1e-9, (t_fail, t_star)
    assert x_fail.shape == (1,) and x_fail[0] > 50.0


def test_heat_exchanger_cross_mid_run_raises_naming_plant_time_and_state():
    """A huge coolant flow from t = 10 min: the explicit solver steps into a temperature
    cross, which must surface as a SimulationError, not as silently wrong numbers."""
    p = plants.get("heat_exchanger")
    t = time_grid(p)
    u = np.where(t < 10.0, 40.0, 1e8)[:, None]
    with (
        pytest.warns(InputRangeWarning),
        pytest.raises(SimulationError, match="heat_exchanger") as info,
    ):
        simulate(p, t, u, method="RK45")
    msg = str(info.value)
    assert "cross" in msg
    t_fail, x_fail = parse_failure(msg)
    assert 10.0 <= t_fail < 10.2
    assert x_fail.shape == (2,)


def test_identified_model_blow_up_is_a_result_not_a_crash():
    """integrate_zoh (used for identified models): diverged, NaN rows, full length."""

    def f(tt, x, u):
        return np.array([x[0] ** 2 - u[0]])

    t = np.arange(201) * 0.01
    u = np.ones((t.size, 1))
    # a bound: a terminal event keeps the samples before it
    x, status, msg = integrate_zoh(f, t, u, np.array([2.0]), bound=1e6)
    assert status == "diverged", msg
    assert x.shape == (t.size, 1)
    assert np.all(np.isfinite(x[:50])) and np.all(np.isnan(x[-50:]))
    assert 0.5 < parse_failure(msg)[0] < 0.55
    # no bound: the state limit stops it (LSODA would otherwise never return)
    x, status, msg = integrate_zoh(f, t, u, np.array([2.0]))
    assert status == "diverged", msg
    assert x.shape == (t.size, 1) and x[0, 0] == 2.0 and np.all(np.isnan(x[-50:]))
    assert parse_failure(msg)[0] == pytest.approx(math.atanh(0.5), abs=1e-3)


# ---------------------------------------------------------------------------- bad input


@pytest.mark.usefixtures("no_integration")
class TestRejectedBeforeAnyWork:
    def test_input_outside_the_admissible_range(self):
        p = plants.get("heat_exchanger")
        t = time_grid(p)[:20]
        with pytest.raises(InputRangeError, match=r"Fc.*admissible"):
            simulate(p, t, constant(p, t, -1.0))

    def test_column_reflux_above_the_boil_up(self):
        p = plants.get("distillation")  # D = V - L >= 0
        t = time_grid(p)[:20]
        with pytest.raises(InputRangeError, match=r"\bL\b"):
            simulate(p, t, constant(p, t, p.V + 0.1))

    @pytest.mark.parametrize("name", PAPER_PLANTS)
    def test_nan_input(self, name):
        p = plants.get(name)
        t = time_grid(p)[:20]
        u = constant(p, t)
        u[5, 0] = np.nan
        with pytest.raises(InputRangeError, match="NaN"):
            simulate(p, t, u)

    def test_input_of_the_wrong_shape(self):
        p = plants.get("cstr")
        t = time_grid(p)[:20]
        with pytest.raises(ValueError, match=r"\bu\b.*shape"):
            simulate(p, t, np.full((19, 1), 100.0))

    @pytest.mark.parametrize(
        ("t", "sample"), [([0.0, 1.0, 1.0, 2.0], 2), ([0.0, 2.0, 1.0, 3.0], 2)]
    )
    def test_non_monotone_time(self, t, sample):
        p = plants.get("cstr")
        with pytest.raises(TrajectoryError, match=rf"\bt\b.*sample {sample}"):
            simulate(p, np.array(t), np.full((4, 1), 100.0))

    def test_nan_time(self):
        p = plants.get("cstr")
        with pytest.raises(TrajectoryError, match=r"\bt\b"):
            simulate(p, np.array([0.0, np.nan, 2.0]), np.full((3, 1), 100.0))

    def test_bad_initial_state(self):
        p = plants.get("cstr")
        t = time_grid(p)[:20]
        with pytest.raises(ValueError, match="x0"):
            simulate(p, t, constant(p, t), x0=[0.1])
        with pytest.raises(ValueError, match="x0"):
            simulate(p, t, constant(p, t), x0=[np.nan, 440.0])

    @pytest.mark.parametrize("x0", [(160.0, 150.0), (115.0, 30.0)])
    def test_heat_exchanger_initial_temperature_cross(self, x0):
        """Tpo - Tci and Tpi - Tco of opposite sign: the LMTD is undefined."""
        p = plants.get("heat_exchanger")
        t = time_grid(p)[:20]
        with pytest.raises(
            TemperatureCrossError, match=r"heat_exchanger.*Tco.*Tpo.*cross"
        ):
            simulate(p, t, constant(p, t), x0=x0)
        assert issubclass(TemperatureCrossError, ValueError)

    def test_heat_exchanger_cross_in_the_plant_x0(self):
        p = plants.get("heat_exchanger", x0=(160.0, 150.0))
        t = time_grid(p)[:20]
        with pytest.raises(TemperatureCrossError):
            simulate(p, t, constant(p, t))


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("heat_exchanger", 50.0),
        ("cstr", 120.0),
        ("bioreactor", 0.05),
        ("distillation", 3.1),
    ],
)
def test_input_outside_the_operating_range_warns_and_runs(name, value):
    p = plants.get(name)
    t = time_grid(p)[:30]
    with pytest.warns(InputRangeWarning, match=p.input_names[0]) as rec:
        traj = simulate(p, t, constant(p, t, value))
    assert rec[0].filename == __file__  # points at the caller
    assert np.all(np.isfinite(traj.x))


@pytest.mark.parametrize("name", PAPER_PLANTS)
def test_the_operating_range_itself_is_silent(name):
    p = plants.get(name)
    t = time_grid(p)[:30]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for v in (*p.prbs_range, p.u_init[0], p.u_nom[0]):
            simulate(p, t, constant(p, t, v))


def test_check_input_false_skips_the_range_check():
    p = plants.get("heat_exchanger")
    t = time_grid(p)[:20]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        simulate(p, t, constant(p, t, 50.0), check_input=False)
