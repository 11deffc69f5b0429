"""Δ0 (paper Eqs. 2-8) against references that do not use :mod:`nlsysid.canm`.

Two kinds of reference:

* Eq. 2 recomputed here, in a few lines of numpy, from the signals a result returns
  (``t``, ``y_true``, ``y_lin``, the window ``t_f``, the regions of the unstable case), for
  every cell of the paper's Tables 5-6 and for the stable, marginal and unstable cases;
* closed forms: plants written in this file whose true and linearised responses are known
  analytically, so Δ0 follows on paper. The nonlinearity is in the input, ``g(u) = u^2``,
  which keeps every response a sum of exponentials (or sines) of the state's linear part.

The test plants set ``name`` after the class is created, so they stay out of the plant
registry (registry-wide identification tests must not pick them up).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest
from numpy.typing import ArrayLike, NDArray

from nlsysid import canm, plants
from nlsysid.plants import Plant, param
from nlsysid.signals import PRBS, Step

# the step levels of every closed-form plant: u goes from 1 to 2, so the true input term
# g(u) = u^2 rises by 3 while the tangent at u = 1 (slope 2) predicts a rise of 2
U0, U1 = 1.0, 2.0


def _u_level(u: ArrayLike) -> float:
    return float(np.asarray(u, dtype=float).ravel()[0])


@dataclass(frozen=True, kw_only=True)
class _ScalarPlant(Plant):
    """Common declarations of the one-input, output-is-the-first-state test plants."""

    input_names: ClassVar[tuple[str, ...]] = ("u",)
    input_units: ClassVar[tuple[str, ...]] = ("-",)
    output_states: ClassVar[tuple[int, ...]] = (0,)
    time_unit: ClassVar[str] = "s"

    u_init: tuple[float, ...] = (U0,)
    u_nom: tuple[float, ...] = (U1,)
    prbs_range: tuple[float, float] = (0.0, 3.0)
    u_bounds: tuple[float, float] = (-10.0, 10.0)
    dt: float = 0.01
    horizon: float = 10.0
    prbs_period: float = 1.0


@dataclass(frozen=True, kw_only=True)
class FirstOrderSquare(_ScalarPlant):
    """``x' = r x + u^2``, ``y = x``: stable at ``r < 0`` (the default starts at rest under
    ``u = 1``), unstable at ``r > 0``."""

    state_names: ClassVar[tuple[str, ...]] = ("x",)
    state_units: ClassVar[tuple[str, ...]] = ("-",)
    state_scale: ClassVar[tuple[float, ...]] = (1.0,)

    r: float = param(-1.0, unit="1/s", provenance="chosen", doc="rate")
    x0: tuple[float, ...] = (1.0,)  # U0^2 / -r

    def rhs(self, t: float, x: NDArray, u: NDArray) -> NDArray:
        return np.array([self.r * x[0] + u[0] ** 2])

    def jacobian(self, x: ArrayLike, u: ArrayLike) -> tuple[NDArray, NDArray]:
        return np.array([[self.r]]), np.array([[2.0 * _u_level(u)]])


def unstable_square(**changes: float) -> FirstOrderSquare:
    """``x' = 0.5 x + u^2`` from 0."""
    return FirstOrderSquare(r=0.5, x0=(0.0,), **changes)


@dataclass(frozen=True, kw_only=True)
class OscillatorSquare(_ScalarPlant):
    """``x1' = x2``, ``x2' = -x1 + u^2``, ``y = x1``: undamped (marginal), at rest under
    ``u = 1``."""

    state_names: ClassVar[tuple[str, ...]] = ("x1", "x2")
    state_units: ClassVar[tuple[str, ...]] = ("-", "-/s")
    state_scale: ClassVar[tuple[float, ...]] = (1.0, 1.0)

    x0: tuple[float, ...] = (1.0, 0.0)
    horizon: float = 15.0

    def rhs(self, t: float, x: NDArray, u: NDArray) -> NDArray:
        return np.array([x[1], -x[0] + u[0] ** 2])

    def jacobian(self, x: ArrayLike, u: ArrayLike) -> tuple[NDArray, NDArray]:
        return (
            np.array([[0.0, 1.0], [-1.0, 0.0]]),
            np.array([[0.0], [2.0 * _u_level(u)]]),
        )


@dataclass(frozen=True, kw_only=True)
class AffineLinear(_ScalarPlant):
    """``x1' = x2``, ``x2' = -k x1 - c x2 + u + d``: exactly linear (with a drift ``d``);
    ``c`` sets the case (``> 0`` stable, ``= 0`` marginal, ``k < 0`` unstable)."""

    state_names: ClassVar[tuple[str, ...]] = ("x1", "x2")
    state_units: ClassVar[tuple[str, ...]] = ("-", "-/s")
    state_scale: ClassVar[tuple[float, ...]] = (1.0, 1.0)

    k: float = param(1.0, unit="1/s^2", provenance="chosen", doc="stiffness")
    c: float = param(0.6, unit="1/s", provenance="chosen", doc="damping")
    d: float = param(0.3, unit="-/s^2", provenance="chosen", doc="drift")
    x0: tuple[float, ...] = (0.2, 0.0)
    dt: float = 0.02
    horizon: float = 20.0

    def rhs(self, t: float, x: NDArray, u: NDArray) -> NDArray:
        return np.array([x[1], -self.k * x[0] - self.c * x[1] + u[0] + self.d])

    def jacobian(self, x: ArrayLike, u: ArrayLike) -> tuple[NDArray, NDArray]:
        return np.array([[0.0, 1.0], [-self.k, -self.c]]), np.array([[0.0], [1.0]])


# outside the registry (see the module docstring)
FirstOrderSquare.name = "ref_first_order_square"  # type: ignore[misc]
OscillatorSquare.name = "ref_oscillator_square"  # type: ignore[misc]
AffineLinear.name = "ref_affine_linear"  # type: ignore[misc]


# ---------------------------------------------------------------------------- Eq. 2 here


def eq2(
    t: NDArray, y_true: NDArray, y_lin: NDArray, t_end: float, *, minmax: bool = True
) -> float:
    """Eq. 2 on ``[t[0], t_end]``: trapezoids, the end sample interpolated linearly, both
    responses optionally min-max scaled by ``y_true`` over the window."""
    tt = np.append(t[t < t_end], t_end)
    yt = np.interp(tt, t, y_true)
    yl = np.interp(tt, t, y_lin)
    if minmax:
        lo, hi = yt.min(), yt.max()
        yt, yl = (yt - lo) / (hi - lo), (yl - lo) / (hi - lo)
    it, il = np.trapezoid(yt, tt), np.trapezoid(yl, tt)
    return abs(it - il) / abs(it)


def eq7(res: canm.CANMResult) -> tuple[NDArray, float]:
    """Eqs. 6-7 from an unstable result: each region's linear response starts at the
    true output; the min-max scaling is the whole record's."""
    t, yt = res.t, res.y_true
    lo, hi = yt.min(), yt.max()
    bounds = np.searchsorted(t, res.region_bounds)
    parts = []
    for a, b in itertools.pairwise(bounds):
        yl = res.y_lin[a : b + 1].copy()
        yl[0] = yt[a]
        parts.append(
            eq2(
                t[a : b + 1],
                (yt[a : b + 1] - lo) / (hi - lo),
                (yl - lo) / (hi - lo),
                float(t[b]),
                minmax=False,
            )
        )
    return np.asarray(parts), float(np.mean(parts))


# ---------------------------------------------------------------------------- paper cells


@pytest.fixture(scope="module")
def paper_cells() -> dict[tuple[str, str], canm.CANMResult]:
    """Δ0 of every cell of Tables 5-6 under the default reading (seed 0 for the PRBS)."""
    return {
        (p, e.name): canm.delta0(plants.get(p), e, seed=0)
        for p in plants.PAPER_PLANTS
        for e in (Step(), PRBS())
    }


@pytest.mark.parametrize("excitation", ["step", "prbs"])
@pytest.mark.parametrize("plant", plants.PAPER_PLANTS)
def test_paper_cell_delta0_is_eq2_of_its_own_signals(paper_cells, plant, excitation):
    res = paper_cells[(plant, excitation)]
    assert res.case == "stable"
    assert res.delta0 == pytest.approx(
        eq2(res.t, res.y_true, res.y_lin, res.t_f), rel=1e-9, abs=1e-12
    )
    # the class is Eq. 8 of that value
    d = res.delta0
    assert res.level == ("mild" if d <= 0.3 else "medium" if d <= 0.7 else "high")


@pytest.mark.parametrize("plant", plants.PAPER_PLANTS)
def test_paper_step_window_is_the_two_percent_settling_time(paper_cells, plant):
    res = paper_cells[(plant, "step")]
    p = plants.get(plant)
    y_inf = float(p.output(p.steady_state(np.asarray(p.u_nom)))[0])
    band = 0.02 * abs(y_inf - res.y_true[0])
    after = res.t > res.t_f + 1e-9 * res.t[-1]
    assert res.settled and after.any()
    assert np.all(np.abs(res.y_true[after] - y_inf) <= band * (1 + 1e-9))
    # the last sample before t_f is still outside the band
    k = int(np.flatnonzero(~after)[-1])
    assert abs(res.y_true[k] - y_inf) >= band * (1 - 1e-9)


@pytest.mark.parametrize("plant", plants.PAPER_PLANTS)
def test_paper_prbs_window_is_the_whole_record(paper_cells, plant):
    res = paper_cells[(plant, "prbs")]
    assert res.t_f == res.t[-1]


def test_several_operating_points_are_the_mean_of_their_own_eq2():
    p = plants.get("cstr")
    ops = (95.0, 102.0, 108.0)
    res = canm.delta0(p, Step(), canm.CANMOptions(operating_inputs=ops))
    assert len(res.points) == len(ops)
    each = [eq2(r.t, r.y_true, r.y_lin, r.t_f) for r in res.points]
    assert [r.delta0 for r in res.points] == pytest.approx(each, rel=1e-9)
    assert res.delta0 == pytest.approx(np.mean(each), rel=1e-9)  # Eq. 3


# ---------------------------------------------------------------------------- closed forms

BAND = 0.02
T_S = 2.0  # step time of the first-order plant
T_SET = math.log(1.0 / BAND)  # settling time after the step (rate -1): 3 e^-T = 3 BAND


def test_stable_closed_form_at_the_initial_point():
    """Linearised at the state before the step, both responses are
    ``1 + Δ (1 - e^-(t - t_s))`` with Δ = 3 (true) and 2 (tangent): proportional, so
    Δ0 = 1 - 2/3 under min-max scaling, on any window and any grid."""
    res = canm.delta0(
        FirstOrderSquare(), Step(t_step=T_S), canm.CANMOptions(point="initial")
    )
    assert res.case == "stable"
    assert res.t_f == pytest.approx(T_S + T_SET, abs=1e-4)
    assert res.delta0 == pytest.approx(1.0 / 3.0, rel=1e-8)
    assert res.level == "medium"
    assert res.delta0 == pytest.approx(eq2(res.t, res.y_true, res.y_lin, res.t_f))


def test_stable_closed_form_in_physical_units():
    """As above without scaling: the level 1 the record starts at enters ∫ y_true."""
    res = canm.delta0(
        FirstOrderSquare(),
        Step(t_step=T_S),
        canm.CANMOptions(point="initial", normalisation="none"),
    )
    rise = 3.0 * (T_SET - (1.0 - BAND))  # ∫ (y_true - 1) over the window
    expected = (1.0 / 3.0) * rise / (1.0 * (T_S + T_SET) + rise)
    assert res.delta0 == pytest.approx(expected, rel=1e-4)


def test_stable_closed_form_at_the_final_point():
    """Default reading: tangent at the final point (x = 4, u = 2), started at the plant's
    x0 = 1. Before the step it relaxes to its own rest 0 (``y_lin = e^-t``); after it,
    ``y_true - y_lin = (1 - e^-t_s) e^-(t - t_s)``."""
    res = canm.delta0(FirstOrderSquare(), Step(t_step=T_S))
    assert res.case == "stable"
    assert res.options == canm.CANMOptions()
    num = (T_S - (1.0 - math.exp(-T_S))) + (1.0 - math.exp(-T_S)) * (1.0 - BAND)
    den = 3.0 * (T_SET - (1.0 - BAND))
    assert res.delta0 == pytest.approx(num / den, rel=1e-4)
    assert res.delta0 == pytest.approx(eq2(res.t, res.y_true, res.y_lin, res.t_f))


T_S_OSC = 1.0


def test_marginal_closed_form_at_the_initial_point():
    """Undamped: both responses are ``1 + Δ (1 - cos(t - t_s))``, Δ = 3 and 2, so again
    Δ0 = 1/3; the window is one period, 2π."""
    res = canm.delta0(
        OscillatorSquare(), Step(t_step=T_S_OSC), canm.CANMOptions(point="initial")
    )
    assert res.case == "marginal"
    assert res.t_f == pytest.approx(2.0 * math.pi, abs=1e-4)
    assert res.delta0 == pytest.approx(1.0 / 3.0, rel=1e-8)


def test_marginal_closed_form_at_the_final_point():
    """Tangent at (4, 0), u = 2, started at (1, 0): ``y_lin = cos t`` before the step and
    ``4 - 4 cos(t - t_s) + cos t`` after; over [0, 2π] the difference integrates to
    ``t_s - sin t_s`` and ``y_true - 1`` to ``3 (2π - t_s + sin t_s)``."""
    res = canm.delta0(OscillatorSquare(), Step(t_step=T_S_OSC))
    assert res.case == "marginal"
    w = 2.0 * math.pi
    expected = (T_S_OSC - math.sin(T_S_OSC)) / (3.0 * (w - T_S_OSC + math.sin(T_S_OSC)))
    assert res.delta0 == pytest.approx(expected, rel=1e-3)
    assert res.delta0 == pytest.approx(eq2(res.t, res.y_true, res.y_lin, res.t_f))


def test_unstable_closed_form_one_region_sees_the_step():
    """Ten regions of one time unit; the step at 2.5 falls inside region [2, 3]. Every
    other region's tangent is exact (constant input, dynamics linear in x), so Δ0 is that
    region's Eq. 6 value over 10 (Eq. 7). In [2, 3] the true and tangent input terms
    differ by ``(u1 - u0)^2 = 1`` after the step, so ``y_true - y_lin = (e^(a τ) - 1)/a``
    and ``y_true`` is the response of ``x' = a x + c`` from 0, c = 1 then 4."""
    a, t_s, t_a, t_b = 0.5, 2.5, 2.0, 3.0
    res = canm.delta0(unstable_square(), Step(t_step=t_s))
    assert res.case == "unstable"
    np.testing.assert_allclose(res.region_bounds, np.arange(11.0), atol=1e-12)
    tau = t_b - t_s
    x_s = (math.exp(a * t_s) - 1.0) / a
    num = ((math.exp(a * tau) - 1.0) / a - tau) / a
    den = ((math.exp(a * t_s) - math.exp(a * t_a)) / a - (t_s - t_a)) / a + (
        (x_s + 4.0 / a) * (math.exp(a * tau) - 1.0) / a - 4.0 * tau / a
    )
    expected = np.zeros(10)
    expected[2] = num / den
    np.testing.assert_allclose(res.region_delta0, expected, rtol=1e-4, atol=1e-8)
    assert res.delta0 == pytest.approx(expected[2] / 10.0, rel=1e-4)


def test_unstable_delta0_is_eq7_of_its_own_signals():
    res = canm.delta0(unstable_square(), Step(t_step=2.5))
    parts, mean = eq7(res)
    np.testing.assert_allclose(res.region_delta0, parts, rtol=1e-9, atol=1e-12)
    assert res.delta0 == pytest.approx(mean, rel=1e-9)
    # a PRBS whose switches fall inside the regions
    res = canm.delta0(unstable_square(prbs_period=0.35), PRBS(), seed=3)
    parts, mean = eq7(res)
    assert np.count_nonzero(parts > 1e-6) >= 3
    np.testing.assert_allclose(res.region_delta0, parts, rtol=1e-9, atol=1e-12)
    assert res.delta0 == pytest.approx(mean, rel=1e-9)


@pytest.mark.parametrize(
    ("params", "case"),
    [
        ({}, "stable"),
        ({"c": 0.0}, "marginal"),
        ({"k": -0.2}, "unstable"),
    ],
)
@pytest.mark.parametrize(
    "options",
    [
        canm.CANMOptions(),
        canm.CANMOptions(point="initial", window="horizon"),
        canm.CANMOptions(point="start", normalisation="none", band=0.05),
    ],
    ids=lambda o: o.label,
)
def test_an_exactly_linear_plant_has_zero_delta0(params, case, options):
    """Both models run the same experiment from the plant's x0 (``lin_x0="plant"``):
    the affine tangent of a linear plant is the plant, at any point."""
    plant = AffineLinear(**params)
    res = canm.delta0(plant, Step(u_init=0.0, u_final=0.5, t_step=2.0), options)
    assert res.case == case
    assert res.delta0 == pytest.approx(0.0, abs=1e-7)
    assert res.level == "mild"
