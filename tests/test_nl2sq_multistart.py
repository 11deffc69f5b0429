"""NL2SQ's multi-start: distinct, seeded starts, and which minima the starts end in.

The draws are checked on the paper plants' parameters without fitting; the minima on a
toy plant with a known local minimum (fits of a fraction of a second).
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import pytest
from test_nl2sq import Runaway  # the toy plant this one changes

import nlsysid
from nlsysid.data import Trajectory
from nlsysid.identify.base import IdentificationError
from nlsysid.identify.nl2sq import NL2SQ
from nlsysid.identify.nl2sq.multistart import (
    MIN_SEPARATION,
    label_minima,
    minima_note,
    start_values,
)
from nlsysid.identify.nl2sq.parameters import parameter_bounds, parameter_names
from nlsysid.plants.base import Plant, param
from nlsysid.signals import PRBS
from nlsysid.simulate import simulate_excitation


def starts(plant: Plant, n_starts: int, seed: Any = 0, **kw: Any) -> list[np.ndarray]:
    names = parameter_names(plant, None)
    lower, upper, _ = parameter_bounds(plant, names, kw.pop("bounds", None))
    options = {
        "initial_guess": None,
        "perturbation": 0.3,
        "perturbation_kind": "sign",
        **kw,
    }
    return start_values(
        plant,
        names,
        lower,
        upper,
        n_starts=n_starts,
        random_state=seed,
        **options,
    )


def scaled(plant: Plant, rows: list[np.ndarray], perturbation: float = 0.3):
    """The starts in the draw's scaled space ``z = (theta - c) / (perturbation |c|)``."""
    c = np.array([plant.params[n] for n in plant.greybox_params])
    return [(r - c) / (perturbation * np.abs(c)) for r in rows]


def min_separation(z: list[np.ndarray]) -> float:
    return min(np.max(np.abs(a - b)) for a, b in itertools.combinations(z, 2))


# --------------------------------------------------------------------------- draws


@pytest.mark.parametrize("kind", ["sign", "uniform"])
@pytest.mark.parametrize("n_starts", [4, 8])
@pytest.mark.parametrize("name", nlsysid.plants.PAPER_PLANTS)
def test_the_multistart_draws_are_distinct(name, n_starts, kind):
    plant = nlsysid.plants.get(name)
    for seed in range(10):
        z = scaled(plant, starts(plant, n_starts, seed, perturbation_kind=kind))
        assert len(z) == n_starts
        assert min_separation(z) >= MIN_SEPARATION, (name, seed)


def test_one_parameter_sign_starts_take_both_signs_then_draw_inside():
    # the heat exchanger has one grey-box parameter: two sign patterns only
    plant = nlsysid.plants.get("heat_exchanger")
    for seed in range(10):
        z = np.concatenate(scaled(plant, starts(plant, 4, seed)))
        assert sorted(z[:2]) == pytest.approx([-1.0, 1.0])
        assert np.all(np.abs(z[2:]) < 1.0)


def test_three_parameter_sign_starts_are_the_eight_corners():
    plant = nlsysid.plants.get("bioreactor")
    z = scaled(plant, starts(plant, 8, 5))
    corners = {tuple(np.round(r, 12)) for r in z}
    assert corners == set(itertools.product((-1.0, 1.0), repeat=3))


def test_draws_are_reproducible_for_a_random_state():
    plant = nlsysid.plants.get("cstr")
    a, b = starts(plant, 6, 11), starts(plant, 6, 11)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    gen = starts(plant, 6, np.random.default_rng(11))
    assert all(np.array_equal(x, y) for x, y in zip(a, gen, strict=True))
    other = starts(plant, 6, 12)
    assert not all(np.array_equal(x, y) for x, y in zip(a, other, strict=True))
    # more starts keep the earlier ones, and the first is the single-start fit's
    longer = starts(plant, 9, 11)
    assert all(np.array_equal(x, y) for x, y in zip(a, longer, strict=False))
    assert np.array_equal(starts(plant, 1, 11)[0], a[0])


def test_explicit_guess_is_the_first_start_and_the_others_differ():
    plant = nlsysid.plants.get("heat_exchanger")
    rows = starts(plant, 5, 0, initial_guess={"UA": 12.0})
    assert rows[0][0] == 12.0
    z = [(r - 12.0) / (0.3 * 12.0) for r in rows]
    assert min_separation(z) >= MIN_SEPARATION


def test_starts_clipped_at_a_bound_stay_distinct():
    # UA's upper bound 1 % above the centre: every draw past it lands on one point
    plant = nlsysid.plants.get("heat_exchanger")
    ua = plant.params["UA"]
    bounds = {"UA": (0.5 * ua, 1.01 * ua)}
    for kind in ("sign", "uniform"):
        z = scaled(plant, starts(plant, 6, 3, bounds=bounds, perturbation_kind=kind))
        assert min_separation(z) >= MIN_SEPARATION
        assert max(float(r[0]) for r in z) < 0.01 / 0.3


def test_no_room_for_distinct_starts_is_an_error():
    plant = nlsysid.plants.get("heat_exchanger")
    ua = plant.params["UA"]
    with pytest.raises(
        IdentificationError, match="only 1 distinct starts of n_starts=4"
    ):
        starts(plant, 4, 0, bounds={"UA": (0.999 * ua, 1.001 * ua)})


def test_several_starts_without_perturbation_is_an_error():
    plant = nlsysid.plants.get("heat_exchanger")
    with pytest.raises(IdentificationError, match="needs perturbation > 0"):
        NL2SQ(plant=plant, n_starts=2, perturbation=0.0).check_params()
    NL2SQ(plant=plant, n_starts=1, perturbation=0.0).check_params()


# --------------------------------------------------------------------------- minima


@dataclass(frozen=True, kw_only=True)
class Cubic(Runaway):
    """dx/dt = -b x + (a^3 - 3 a) u: the gain is a cubic in ``a`` with a local maximum 2
    at ``a = -1``, so for a true gain above 2 the output error has a local minimum at
    ``a = -1`` (every start below ``a = 1`` ends there) beside the global one."""

    greybox_params: ClassVar[tuple[str, ...]] = ("a",)

    a: float = param(1.0, unit="-", provenance="chosen", bounds=(-math.inf, math.inf))

    def rhs(self, t, x, u):
        return np.array([-self.b * x[0] + (self.a**3 - 3.0 * self.a) * u[0]])

    def jacobian(self, x, u):
        return np.array([[-self.b]]), np.array([[self.a**3 - 3.0 * self.a]])


# set after the class body so that the toy plant stays out of the plant registry
Cubic.name = "cubic_toy"

#: the data's true ``a``: gain a^3 - 3a = 5
TRUE_A = 2.2790187861665


@pytest.fixture(scope="module")
def cubic_data() -> Trajectory:
    truth = Cubic(a=TRUE_A)
    return simulate_excitation(truth, PRBS(), rng=np.random.default_rng(0), rtol=1e-10)


def test_starts_in_two_basins_are_reported_as_different_minima(cubic_data):
    # around a = 1 with a 50 % perturbation: one start at 0.5 (local minimum a = -1),
    # one at 1.5 (the truth)
    model = NL2SQ(plant=Cubic(a=1.0), perturbation=0.5, n_starts=2, random_state=0)
    model.fit(cubic_data)
    assert model.n_distinct_minima_ == 2
    assert model.params_["a"] == pytest.approx(TRUE_A, rel=1e-6)
    finals = sorted(r["final"]["a"] for r in model.starts_)
    assert finals[0] == pytest.approx(-1.0, abs=1e-3)
    other = model.starts_[1 - model.best_start_]
    assert other["minimum"] == 1
    assert other["cost"] > 1e3 * model.cost_
    assert other["distance"] > 1.0
    summary = model.summary()
    assert summary["n_distinct_minima"] == 2
    assert "ended in 2 different minima" in summary["multistart"]
    assert summary["multistart"] == model.multistart_note_
    rows = summary["starts"]
    assert [r["start"] for r in rows] == [0, 1]
    assert {"initial", "final", "cost", "distance", "minimum", "converged"} <= set(
        rows[0]
    )
    json.dumps(summary)


def test_starts_in_one_basin_are_reported_as_one_minimum(cubic_data):
    model = NL2SQ(plant=Cubic(a=2.0), n_starts=4, random_state=0).fit(cubic_data)
    initial = [r["initial"]["a"] for r in model.starts_]
    assert len(set(initial)) == 4
    assert model.n_distinct_minima_ == 1
    assert all(r["minimum"] == 0 for r in model.starts_)
    assert all(
        r["final"]["a"] == pytest.approx(TRUE_A, rel=1e-6) for r in model.starts_
    )
    note = model.summary()["multistart"]
    assert note.startswith("all 4 starts ended in the same minimum")
    assert "different minima" not in note


def test_a_single_start_says_no_other_minima_were_looked_for(cubic_data):
    model = NL2SQ(plant=Cubic(a=2.0), random_state=0).fit(cubic_data)
    assert model.n_distinct_minima_ == 1
    assert model.summary()["multistart"].startswith("one start")
    assert len(model.summary()["starts"]) == 1


def test_starts_stopped_by_the_budget_are_named(cubic_data):
    model = NL2SQ(plant=Cubic(a=2.0), n_starts=3, max_nfev=1, random_state=0)
    model.fit(cubic_data)
    assert not any(r["converged"] for r in model.starts_)
    assert "stopped at the evaluation budget" in model.multistart_note_


def row(k: int, cost: float, a: float) -> dict[str, Any]:
    return {"start": k, "cost": cost, "final": {"a": a}, "converged": True}


def test_label_minima_tolerances():
    # noise-free fits: costs at the integrator's error level count as equal
    rows = [row(0, 3e-12, 1.0), row(1, 8e-12, 1.0 + 1e-6)]
    assert label_minima(rows, 0, n_residuals=200) == 1
    # equal costs, parameters 5 % apart: a flat valley, two end points
    rows = [row(0, 1.0, 1.0), row(1, 1.0, 1.05)]
    assert label_minima(rows, 0, n_residuals=200) == 2
    assert rows[1]["distance"] == pytest.approx(0.05 / 1.05)
    # same parameters to 1e-4, costs 1 % apart: two
    rows = [row(0, 1.0, 1.0), row(1, 1.01, 1.0001), row(2, 1.0 + 1e-6, 1.0)]
    assert label_minima(rows, 0, n_residuals=200) == 2
    assert [r["minimum"] for r in rows] == [0, 1, 0]
    assert rows[1]["cost_ratio"] == pytest.approx(1.01)
    note = minima_note(rows, 0)
    assert "start(s) 0, 2 at cost 1" in note
    assert "start(s) 1 at cost 1.01" in note


def test_a_zero_centre_is_perturbed_in_absolute_units():
    # |c| = 0 gives no relative step: the step is the perturbation itself
    plant = Cubic()
    rows = starts(plant, 4, 0, initial_guess={"a": 0.0})
    z = [r / 0.3 for r in rows]
    assert z[0][0] == 0.0
    assert sorted(float(r[0]) for r in z[1:3]) == pytest.approx([-1.0, 1.0])
    assert min_separation(z) >= MIN_SEPARATION
