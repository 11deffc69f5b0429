"""Excitations: PRBS (random and maximum-length) and step, zero-order held on the grid."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nlsysid import PRBS, Step, plants
from nlsysid.plants import PAPER_PLANTS
from nlsysid.signals import ExcitationError
from nlsysid.simulate import time_grid


def rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(seed)


def switches(u: np.ndarray) -> np.ndarray:
    """Indices ``i`` with ``u[i] != u[i - 1]``."""
    return np.flatnonzero(np.any(np.diff(u, axis=0) != 0, axis=1)) + 1


# ---------------------------------------------------------------------------- PRBS


@pytest.mark.parametrize("name", PAPER_PLANTS)
def test_prbs_defaults_come_from_the_plant(name):
    p = plants.get(name)
    t = time_grid(p)
    u = PRBS().sample(t, plant=p, rng=rng(0))
    assert u.shape == (t.size, 1)
    assert set(np.unique(u)) == set(p.prbs_range)  # exactly the two levels
    s = switches(u)
    assert s.size >= 1
    # the default clock is the plant's prbs_period: switches only at its multiples
    phase = t[s] / p.prbs_period
    np.testing.assert_allclose(phase, np.round(phase), atol=1e-9)


def test_prbs_reproducible_for_a_seed_and_different_for_another():
    p = plants.get("cstr")
    t = time_grid(p)
    a = PRBS().sample(t, plant=p, rng=rng(7))
    b = PRBS().sample(t, plant=p, rng=rng(7))
    c = PRBS().sample(t, plant=p, rng=rng(8))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    # the same holds for the maximum-length kind (its start phase is drawn)
    m = PRBS(kind="mls", mls_bits=5)
    np.testing.assert_array_equal(
        m.sample(t, plant=p, rng=rng(7)), m.sample(t, plant=p, rng=rng(7))
    )
    assert not np.array_equal(
        m.sample(t, plant=p, rng=rng(7)), m.sample(t, plant=p, rng=rng(8))
    )


def test_prbs_draws_only_from_the_generator_it_is_given():
    p = plants.get("cstr")
    t = time_grid(p)
    np.random.seed(0)  # noqa: NPY002 - global state must not matter
    a = PRBS().sample(t, plant=p, rng=rng(3))
    np.random.seed(1)  # noqa: NPY002 - global state must not matter
    b = PRBS().sample(t, plant=p, rng=rng(3))
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ExcitationError, match="rng"):
        PRBS().sample(t, plant=p)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    dt=st.sampled_from([0.01, 0.02, 0.03, 0.1, 0.7, 10.0]),
    ratio=st.floats(0.6, 25.0),
    n=st.integers(20, 400),
    t0=st.sampled_from([0.0, 3.0, -1.25]),
    low=st.floats(-5.0, 5.0),
    width=st.floats(1e-3, 10.0),
)
def test_prbs_switches_only_at_clock_multiples(seed, dt, ratio, n, t0, low, width):
    """Two levels; each switch is at the first sample at or after a clock multiple
    (switching is generally non-uniform relative to the grid)."""
    p = plants.get("test_first_order")
    period = ratio * dt
    t = t0 + np.arange(n) * dt
    high = low + width
    u = PRBS(low=low, high=high, clock_period=period).sample(t, plant=p, rng=rng(seed))[
        :, 0
    ]
    assert set(np.unique(u)) <= {low, high}
    clock = np.floor(
        (t - t0) / period + 1e-9
    )  # index of the clock interval of each sample
    for i in switches(u[:, None]):
        assert clock[i] > clock[i - 1], (i, t[i - 1], t[i], period)
    # constant within each clock interval
    for k in np.unique(clock):
        assert np.unique(u[clock == k]).size == 1


def test_prbs_levels_are_balanced_in_the_long_run():
    p = plants.get("test_first_order")
    t = np.arange(20000) * 1.0
    u = PRBS(clock_period=1.0).sample(t, plant=p, rng=rng(11))[:, 0]
    high = np.mean(u == p.prbs_range[1])
    assert 0.48 < high < 0.52
    # independent intervals: about half of the clock edges switch
    assert 0.48 < switches(u[:, None]).size / t.size < 0.52


@pytest.mark.parametrize("bits", [5, 6, 7, 8, 9, 10, 11])
def test_mls_is_a_maximum_length_sequence(bits):
    """Period 2**n - 1, balanced to one, two-valued circular autocorrelation (N, -1)."""
    p = plants.get("test_first_order")
    n = 2**bits - 1
    t = np.arange(3 * n) * 1.0  # one sample per clock interval
    lo, hi = p.prbs_range
    u = PRBS(kind="mls", mls_bits=bits, clock_period=1.0).sample(
        t, plant=p, rng=rng(bits)
    )
    u = u[:, 0]
    assert set(np.unique(u)) == {lo, hi}
    np.testing.assert_array_equal(u[:n], u[n : 2 * n])
    np.testing.assert_array_equal(u[:n], u[2 * n :])
    s = np.where(u[:n] == hi, 1, -1)
    assert abs(int(s.sum())) == 1  # 2**(n-1) of one level, 2**(n-1) - 1 of the other
    auto = np.array([np.dot(s, np.roll(s, k)) for k in range(n)])
    assert auto[0] == n
    np.testing.assert_array_equal(auto[1:], -1)  # so no shorter period either


def test_mls_with_a_longer_clock_and_a_finer_grid():
    p = plants.get("test_first_order")
    bits, n = 5, 31
    t = np.arange(2 * n * 4) * 0.25  # four samples per clock interval
    u = PRBS(kind="mls", mls_bits=bits, clock_period=1.0).sample(t, plant=p, rng=rng(0))
    per_interval = u[::4, 0]
    np.testing.assert_array_equal(u[:, 0], np.repeat(per_interval, 4))
    np.testing.assert_array_equal(per_interval[:n], per_interval[n:])


@pytest.mark.parametrize("start", ["low", "high"])
def test_prbs_start_level(start):
    p = plants.get("cstr")
    t = time_grid(p)
    for seed in range(5):
        u = PRBS(start=start).sample(t, plant=p, rng=rng(seed))[:, 0]
        first = t < p.prbs_period - 1e-9
        assert np.all(u[first] == p.prbs_range[start == "high"])


def test_prbs_nominal_start_holds_u_init_for_the_first_interval():
    p = plants.get("cstr")
    t = time_grid(p)
    u = PRBS(start="nominal").sample(t, plant=p, rng=rng(0))[:, 0]
    first = t < p.prbs_period - 1e-9
    assert np.all(u[first] == p.u_init[0])
    assert set(np.unique(u[~first])) <= set(p.prbs_range)


def test_prbs_explicit_levels_and_clock_override_the_plant():
    p = plants.get("heat_exchanger")
    t = time_grid(p)
    u = PRBS(low=38.0, high=42.0, clock_period=1.5).sample(t, plant=p, rng=rng(1))
    assert set(np.unique(u)) == {38.0, 42.0}
    s = switches(u)
    np.testing.assert_allclose(t[s] / 1.5, np.round(t[s] / 1.5), atol=1e-9)


@pytest.mark.parametrize(("low", "high"), [(2.0, 1.0), (1.0, 1.0)])
def test_prbs_low_not_below_high_is_an_error(low, high):
    with pytest.raises(ExcitationError, match=r"low.*high"):
        PRBS(low=low, high=high)


def test_prbs_one_level_given_against_the_plant_range():
    p = plants.get("heat_exchanger")  # prbs_range (36, 44)
    with pytest.raises(ExcitationError, match=r"low.*high"):
        PRBS(low=50.0).sample(time_grid(p), plant=p, rng=rng(0))
    with pytest.raises(ExcitationError, match=r"low.*high"):
        PRBS(high=30.0).levels(p)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"clock_period": 0.0}, "clock_period"),
        ({"clock_period": -1.0}, "clock_period"),
        ({"kind": "gaussian"}, "kind"),
        ({"start": "middle"}, "start"),
    ],
)
def test_prbs_bad_fields_are_named(kwargs, field):
    with pytest.raises(ExcitationError, match=field):
        PRBS(**kwargs)


def test_prbs_unsupported_register_length():
    p = plants.get("test_first_order")
    with pytest.raises(ExcitationError, match="mls_bits"):
        PRBS(kind="mls", mls_bits=4).sample(np.arange(10.0), plant=p, rng=rng(0))


# ---------------------------------------------------------------------------- step


@pytest.mark.parametrize("name", PAPER_PLANTS)
def test_step_levels_default_to_u_init_then_u_nom(name):
    p = plants.get(name)
    t = time_grid(p)
    t_step = t[t.size // 4]
    u = Step(t_step=t_step).sample(t, plant=p)
    assert u.shape == (t.size, 1)
    assert np.all(u[t < t_step, 0] == p.u_init[0])
    assert np.all(u[t >= t_step, 0] == p.u_nom[0])
    assert Step().levels(p) == (p.u_init[0], p.u_nom[0])
    # default t_step = 0: the nominal input from the first sample
    assert np.all(Step().sample(t, plant=p)[:, 0] == p.u_nom[0])


@pytest.mark.parametrize("name", PAPER_PLANTS)
def test_step_fraction_is_the_same_step_as_its_time(name):
    """``t_step_fraction`` f is the step at ``f`` x the record's length, on every plant."""
    p = plants.get(name)
    t = time_grid(p)
    t_step = 0.25 * (t[-1] - t[0])
    u = Step(t_step_fraction=0.25).sample(t, plant=p)
    np.testing.assert_array_equal(u, Step(t_step=t_step).sample(t, plant=p))
    # a grid that starts later: the fraction counts from its first sample
    u_late = Step(t_step_fraction=0.25).sample(t + 7.0, plant=p)
    np.testing.assert_array_equal(u_late, u)
    assert np.all(Step(t_step_fraction=0.0).sample(t, plant=p) == p.u_nom[0])


def test_a_step_inside_the_record_excites_a_step_at_zero_does_not():
    from nlsysid.excitation_order import excitation_order

    p = plants.get("cstr")  # u_init 100 -> u_nom 102
    t = time_grid(p)
    assert excitation_order(Step().sample(t, plant=p))[0] == 0
    assert excitation_order(Step(t_step_fraction=0.25).sample(t, plant=p))[0] >= 1


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"t_step_fraction": 1.0}, r"t_step_fraction must be in \[0, 1\), got 1.0"),
        ({"t_step_fraction": -0.1}, "t_step_fraction must be in"),
        ({"t_step_fraction": float("nan")}, "t_step_fraction must be finite"),
        ({"t_step_fraction": 0.2, "t_step": 3.0}, "not both"),
    ],
)
def test_bad_step_fraction_names_the_field(kw, match):
    with pytest.raises(ExcitationError, match=match):
        Step(**kw)


def test_holdout_test_step_keeps_the_step_time():
    from nlsysid.protocols import fresh_excitation

    p = plants.get("cstr")
    for step in (Step(t_step_fraction=0.25), Step(t_step=2.0, u_init=99.0)):
        fresh = fresh_excitation(step, p, rng(3))
        assert (fresh.t_step, fresh.t_step_fraction) == (
            step.t_step,
            step.t_step_fraction,
        )
        assert fresh.u_init == step.u_init
        lo, hi = p.prbs_range
        assert lo <= fresh.u_final <= hi
        assert abs(fresh.u_final - step.levels(p)[1]) >= 0.25 * (hi - lo)


def test_step_explicit_levels():
    p = plants.get("cstr")
    t = time_grid(p)
    u = Step(u_init=95.0, u_final=105.0, t_step=2.0).sample(t, plant=p)[:, 0]
    assert set(u[t < 2.0 - 1e-9]) == {95.0} and set(u[t >= 2.0 - 1e-9]) == {105.0}


@settings(max_examples=80, deadline=None)
@given(
    dt=st.sampled_from([0.01, 0.02, 0.03, 0.07, 0.1, 0.3, 10.0]),
    k=st.integers(1, 300),
    t0=st.sampled_from([0.0, 5.0]),
)
def test_step_at_a_grid_time_switches_on_that_sample(dt, k, t0):
    """A step at ``k * dt`` switches at sample ``k`` despite the rounding of ``k * dt``."""
    p = plants.get("test_first_order")
    t = t0 + np.arange(k + 5) * dt
    u = Step(u_init=0.0, u_final=1.0, t_step=k * dt).sample(t, plant=p)[:, 0]
    assert np.flatnonzero(u).min() == k and np.all(u[k:] == 1.0)


def test_step_rejects_non_finite_fields():
    for f in ("u_init", "u_final", "t_step"):
        with pytest.raises(ExcitationError, match=f):
            Step(**{f: float("nan")})
