"""Excitations per input (issue 24): levels, step times, clocks and random streams.

A one-input plant's signals must stay bit-identical to those before per-input excitations:
:func:`old_prbs` and :func:`old_step` are the previous implementation's formulas, and
:data:`SISO_SHA256` the checksum of a set of SISO signals computed on the commit before the
change (c20364f).
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from nlsysid import PRBS, Step, plants
from nlsysid.plants import PAPER_PLANTS
from nlsysid.signals import ExcitationError, _mls
from nlsysid.simulate import simulate_excitation, time_grid
from tests.mimo_plants import ToyMIMO

#: sha256 of :func:`siso_signals` on c20364f (before per-input excitations)
SISO_SHA256 = "7544ad792cf66a0d21cf49e0c7a995c34685cee79fe68845fe4b47e24f76f150"


def rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(seed)


def switches(u: np.ndarray) -> np.ndarray:
    return np.flatnonzero(np.diff(u) != 0) + 1


def old_prbs(e: PRBS, t: np.ndarray, p: plants.Plant, g: np.random.Generator):
    """The one-input PRBS as it was drawn before (c20364f), for ``e`` on plant ``p``."""
    lo = p.prbs_range[0] if e.low is None else e.low
    hi = p.prbs_range[1] if e.high is None else e.high
    period = p.prbs_period if e.clock_period is None else e.clock_period
    k = np.floor((t - t[0]) / period + 1e-9).astype(int)
    n_int = int(k[-1]) + 1
    if e.kind == "random":
        bits = g.integers(0, 2, size=n_int).astype(bool)
    else:
        bits = _mls(e.mls_bits, n_int, g)
    if e.start in ("low", "high"):
        bits[0] = e.start == "high"
    u = np.where(bits[k], float(hi), float(lo))
    if e.start == "nominal":
        u[k == 0] = p.u_init[0]
    return u[:, None]


def old_step(e: Step, t: np.ndarray, p: plants.Plant) -> np.ndarray:
    """The one-input step as it was before (c20364f)."""
    a = float(p.u_init[0] if e.u_init is None else e.u_init)
    b = float(p.u_nom[0] if e.u_final is None else e.u_final)
    if e.t_step_fraction is None:
        t_step = float(e.t_step)
    else:
        t_step = e.t_step_fraction * float(t[-1] - t[0])
    tol = 1e-9 * max(abs(t_step), float(t[-1] - t[0]))
    return np.where(t - t[0] >= t_step - tol, b, a)[:, None]


def siso_signals() -> bytes:
    """A set of SISO signals and the generator's next draw after each."""
    parts = []
    for n in PAPER_PLANTS:
        p = plants.get(n)
        t = time_grid(p)
        for e in (
            PRBS(),
            PRBS(kind="mls", mls_bits=7),
            PRBS(start="nominal"),
            PRBS(clock_period=1.3 * p.dt),
            Step(t_step_fraction=0.25),
        ):
            g = rng(2024)
            parts.append(e.sample(t, plant=p, rng=g))
            parts.append(g.integers(0, 2**62, size=1).astype(float)[:, None])
    return np.concatenate(parts).tobytes()


# ---------------------------------------------------------------------------- SISO unchanged


def test_siso_signals_match_the_checksum_of_the_previous_implementation():
    assert hashlib.sha256(siso_signals()).hexdigest() == SISO_SHA256


SISO_PRBS = [
    PRBS(),
    PRBS(kind="mls", mls_bits=5),
    PRBS(start="low"),
    PRBS(start="high"),
    PRBS(start="nominal"),
    PRBS(clock_period=0.37),
]


@pytest.mark.parametrize("name", [*PAPER_PLANTS, "cascaded_tanks"])
@pytest.mark.parametrize("seed", [0, 11])
def test_siso_prbs_is_the_old_formula_bit_for_bit(name, seed):
    p = plants.get(name)
    t = time_grid(p)
    for e in SISO_PRBS:
        g_new, g_old = rng(seed), rng(seed)
        np.testing.assert_array_equal(
            e.sample(t, plant=p, rng=g_new), old_prbs(e, t, p, g_old)
        )
        # and the generator is left where it was: later draws (noise, split) unchanged
        assert g_new.bit_generator.state == g_old.bit_generator.state
        assert g_new.bit_generator.seed_seq.n_children_spawned == 0


@pytest.mark.parametrize("name", PAPER_PLANTS)
def test_siso_step_is_the_old_formula_bit_for_bit(name):
    p = plants.get(name)
    t = time_grid(p)
    for e in (
        Step(),
        Step(t_step_fraction=0.25),
        Step(t_step=3 * p.dt),
        Step(u_init=1.0, u_final=2.0, t_step=p.dt),
    ):
        np.testing.assert_array_equal(e.sample(t, plant=p), old_step(e, t, p))


def test_a_one_value_list_is_the_shared_value_on_a_siso_plant():
    p = plants.get("cstr")
    t = time_grid(p)
    a = PRBS(low=[95.0], high=[105.0], clock_period=[0.3]).sample(
        t, plant=p, rng=rng(1)
    )
    b = PRBS(low=95.0, high=105.0, clock_period=0.3).sample(t, plant=p, rng=rng(1))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(
        Step(u_final=[101.0], t_step=[1.0]).sample(t, plant=p),
        Step(u_final=101.0, t_step=1.0).sample(t, plant=p),
    )


# ---------------------------------------------------------------------------- streams


def test_input_0_draws_as_a_siso_prbs_and_the_others_from_spawned_streams():
    toy = ToyMIMO()
    t = time_grid(toy)
    u = PRBS().sample(t, plant=toy, rng=rng(5))
    assert u.shape == (t.size, 2)
    siso = plants.get(
        "test_first_order", prbs_range=toy.prbs_range, prbs_period=toy.prbs_period
    )
    np.testing.assert_array_equal(u[:, :1], PRBS().sample(t, plant=siso, rng=rng(5)))
    child = rng(5).spawn(1)[0]
    np.testing.assert_array_equal(u[:, 1:], PRBS().sample(t, plant=siso, rng=child))


def test_per_input_streams_are_reproducible_and_independent():
    toy = ToyMIMO()
    t = np.arange(20000) * 0.1
    e = PRBS(clock_period=0.1)
    a = e.sample(t, plant=toy, rng=rng(3))
    np.testing.assert_array_equal(a, e.sample(t, plant=toy, rng=rng(3)))
    assert not np.array_equal(a, e.sample(t, plant=toy, rng=rng(4)))
    assert not np.array_equal(a[:, 0], a[:, 1])
    # independent streams: uncorrelated to sampling error (1/sqrt(N) = 0.007)
    assert abs(np.corrcoef(a[:, 0], a[:, 1])[0, 1]) < 0.03
    # the same for the maximum-length kind: each input its own start phase
    m = PRBS(kind="mls", mls_bits=9, clock_period=0.1).sample(t, plant=toy, rng=rng(3))
    assert not np.array_equal(m[:, 0], m[:, 1])


def test_a_second_sample_from_one_generator_draws_new_streams_for_every_input():
    toy = ToyMIMO()
    t = time_grid(toy)
    g = rng(8)
    first, second = (PRBS().sample(t, plant=toy, rng=g) for _ in range(2))
    assert not np.array_equal(first[:, 0], second[:, 0])
    assert not np.array_equal(first[:, 1], second[:, 1])


# ---------------------------------------------------------------------------- levels, clocks


def test_prbs_levels_per_input_from_the_excitation_or_the_plant():
    toy = ToyMIMO(prbs_range=((0.0, 1.0), (2.0, 3.0)))
    t = time_grid(toy)
    u = PRBS().sample(t, plant=toy, rng=rng(0))
    assert set(np.unique(u[:, 0])) == {0.0, 1.0}
    assert set(np.unique(u[:, 1])) == {2.0, 3.0}
    u = PRBS(low=[0.2, 0.1], high=0.9).sample(t, plant=ToyMIMO(), rng=rng(0))
    assert set(np.unique(u[:, 0])) == {0.2, 0.9}
    assert set(np.unique(u[:, 1])) == {0.1, 0.9}
    np.testing.assert_array_equal(
        PRBS(low=[0.2, 0.1], high=0.9).level_table(ToyMIMO()), [[0.2, 0.1], [0.9, 0.9]]
    )


def test_prbs_clock_per_input():
    toy = ToyMIMO(prbs_period=(1.0, 3.0))
    t = time_grid(toy)
    for e, clocks in (
        (PRBS(), (1.0, 3.0)),
        (PRBS(clock_period=[0.5, 2.5]), (0.5, 2.5)),
    ):
        u = e.sample(t, plant=toy, rng=rng(2))
        for j, c in enumerate(clocks):
            s = switches(u[:, j])
            assert s.size >= 3
            np.testing.assert_allclose(t[s] / c, np.round(t[s] / c), atol=1e-9)
        assert e.period_of(toy, 1) == clocks[1]


def test_prbs_nominal_start_per_input():
    toy = ToyMIMO()
    t = time_grid(toy)
    u = PRBS(start="nominal").sample(t, plant=toy, rng=rng(0))
    first = t < toy.prbs_period - 1e-9
    np.testing.assert_array_equal(u[first], np.tile(toy.u_init, (first.sum(), 1)))


def test_step_per_input_levels_and_times():
    toy = ToyMIMO()
    t = time_grid(toy)
    u = Step(u_final=[0.9, 0.1], t_step=[2.0, 5.0]).sample(t, plant=toy)
    assert u.shape == (t.size, 2)
    np.testing.assert_array_equal(u[:, 0], np.where(t >= 2.0 - 1e-9, 0.9, 0.5))
    np.testing.assert_array_equal(u[:, 1], np.where(t >= 5.0 - 1e-9, 0.1, 0.5))
    u = Step(t_step_fraction=[0.25, 0.5]).sample(t, plant=toy)
    assert switches(u[:, 0])[0] == round(0.25 * (t.size - 1))
    assert switches(u[:, 1])[0] == round(0.5 * (t.size - 1))
    # defaults: the plant's u_init -> u_nom, input by input
    assert Step().levels_of(toy, 1) == (toy.u_init[1], toy.u_nom[1])


@pytest.mark.parametrize("sel", [[1], ["u2"]])
def test_step_in_one_input_with_the_others_held(sel):
    toy = ToyMIMO()
    t = time_grid(toy)
    e = Step(inputs=sel, t_step_fraction=0.25)
    u = e.sample(t, plant=toy)
    assert np.all(u[:, 0] == toy.u_init[0])  # held at its initial level
    assert set(np.unique(u[:, 1])) == {toy.u_init[1], toy.u_nom[1]}
    assert e.stepped(toy) == (1,)
    assert e.levels_of(toy, 0) == (toy.u_init[0], toy.u_init[0])


def test_the_lv_column_runs_under_step_and_prbs():
    p = plants.get("distillation_lv")
    for e in (Step(), Step(inputs=["V"]), PRBS()):
        tr = simulate_excitation(p, e, rng=rng(0), horizon=20.0)
        assert tr.u.shape == (201, 2) and tr.y.shape == (201, 2)
        assert np.all(np.isfinite(tr.y))
    u = PRBS().sample(time_grid(p), plant=p, rng=rng(0))
    for j in range(2):
        assert set(np.unique(u[:, j])) == set(p.prbs_range_of(j))


# ---------------------------------------------------------------------------- errors


@pytest.mark.parametrize(
    ("e", "match"),
    [
        (
            PRBS(high=[1.0, -0.5]),
            r"prbs: low\[1\] \(u2\) \(0.0\) must be below high\[1\]",
        ),
        (
            PRBS(low=[0.1, 0.2, 0.3]),
            r"prbs: low has 3 values.*toy_mimo has 2 \(u1, u2\)",
        ),
        (PRBS(clock_period=[1.0]), r"prbs: clock_period has 1 values"),
        (Step(u_final=[1.0, 2.0, 3.0]), r"step: u_final has 3 values"),
        (Step(t_step=[1.0, 2.0, 3.0]), r"step: t_step has 3 values"),
        (Step(inputs=["u3"]), r"step: inputs\[0\] = 'u3' is not an input of toy_mimo"),
        (Step(inputs=[2]), r"step: inputs\[0\] = 2 is not an input"),
        (Step(inputs=[0, "u1"]), r"step: inputs\[1\] repeats input u1"),
    ],
)
def test_a_bad_per_input_field_names_the_field_and_the_input(e, match):
    toy = ToyMIMO()
    with pytest.raises(ExcitationError, match=match):
        e.check(toy)
    # and sample refuses before drawing anything
    g = rng(0)
    state = g.bit_generator.state
    with pytest.raises(ExcitationError, match=match):
        e.sample(time_grid(toy), plant=toy, rng=g)
    assert g.bit_generator.state == state


def test_the_plant_range_of_the_named_input_is_the_one_refused():
    toy = ToyMIMO(prbs_range=((0.0, 1.0), (2.0, 3.0)))
    with pytest.raises(ExcitationError, match=r"low\[1\] \(u2\) \(2.0\).*high\[1\]"):
        PRBS(high=1.5).check(toy)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (
            {"low": [0.5, 0.5], "high": [0.6, 0.4]},
            r"prbs: low\[1\] \(0.5\) must be below",
        ),
        ({"low": [0.1, 0.2], "high": [0.5, 0.6, 0.7]}, "low has 2 values and high 3"),
        ({"clock_period": [1.0, 0.0]}, r"clock_period\[1\] must be positive"),
        ({"low": [0.1, "a"]}, r"low\[1\] must be a number"),
        ({"low": []}, "low is an empty list"),
    ],
)
def test_prbs_fields_checked_without_a_plant(kwargs, match):
    with pytest.raises(ExcitationError, match=match):
        PRBS(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"u_final": [1.0, float("nan")]}, r"u_final\[1\] must be finite"),
        ({"t_step": [1.0, -1.0]}, r"t_step\[1\] must be >= 0"),
        ({"t_step_fraction": [0.2, 1.0]}, r"t_step_fraction\[1\] must be in \[0, 1\)"),
        ({"t_step_fraction": [0.2, 0.3], "t_step": [0.0, 1.0]}, "not both"),
        ({"inputs": []}, "inputs must be a non-empty list"),
        ({"inputs": [True]}, "inputs must be a non-empty list"),
    ],
)
def test_step_fields_checked_without_a_plant(kwargs, match):
    with pytest.raises(ExcitationError, match=match):
        Step(**kwargs)


def test_the_one_input_accessors_refuse_several_inputs():
    toy = ToyMIMO()
    for call in (
        lambda: Step().levels(toy),
        lambda: PRBS().levels(toy),
        lambda: PRBS().period(toy),
    ):
        with pytest.raises(ExcitationError, match=r"toy_mimo has 2 inputs.*levels_of"):
            call()


def test_hydra_lists_become_tuples():
    from omegaconf import OmegaConf

    e = PRBS(low=OmegaConf.create([0.1, 0.2]), clock_period=np.array([1.0, 2.0]))
    assert e.low == (0.1, 0.2) and e.clock_period == (1.0, 2.0)
    assert hash(e) == hash(PRBS(low=(0.1, 0.2), clock_period=(1.0, 2.0)))
    assert Step(inputs=OmegaConf.create(["u2"])).inputs == ("u2",)
