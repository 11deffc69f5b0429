"""NL2SQ (paper §3.2): grey-box Levenberg–Marquardt on the simulation error.

Noise-free simulated data, shortened records (the known answer stays honest: the data
come from the true plant, integrated more tightly than the model, rtol 1e-10 vs 1e-8).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest

import nlsysid
from nlsysid import protocols
from nlsysid.data import Trajectory
from nlsysid.identify.base import IdentificationError
from nlsysid.identify.nl2sq import NL2SQ
from nlsysid.identify.sensitivity import ParameterDerivative, integrate_sensitivities
from nlsysid.plants.base import Plant, param
from nlsysid.signals import PRBS
from nlsysid.simulate import integrate_zoh, simulate_excitation

#: shortened grids (plant time units): a few PRBS switches each, fits of 1-5 s
GRIDS = {
    "three_tank": {"horizon": 6000.0, "dt": 20.0},
    "cstr": {"horizon": 4.0, "dt": 0.02},
    "heat_exchanger": {"horizon": 30.0, "dt": 0.2},
    "bioreactor": {"horizon": 20.0, "dt": 0.05},
    "distillation": {"horizon": 30.0, "dt": 0.25},
}


def prbs_data(name: str, seed: int = 0) -> tuple[Plant, protocols.Split]:
    plant = nlsysid.plants.get(name)
    rng = np.random.default_rng(seed)
    data = simulate_excitation(plant, PRBS(), rng=rng, rtol=1e-10, **GRIDS[name])
    split = protocols.get("paper").split(data, None, rng)
    return plant, split


@pytest.fixture(scope="module")
def he() -> tuple[Plant, protocols.Split]:
    return prbs_data("heat_exchanger")


@pytest.fixture(scope="module")
def bio() -> tuple[Plant, protocols.Split]:
    return prbs_data("bioreactor")


def max_rel_error(model: NL2SQ, plant: Plant) -> float:
    return max(abs(v / plant.params[k] - 1.0) for k, v in model.params_.items())


# --------------------------------------------------------------------------- recovery


@pytest.mark.parametrize("name", nlsysid.plants.PAPER_PLANTS)
def test_nl2sq_recovers_true_parameters_from_30_percent(name):
    plant, split = prbs_data(name)
    model = nlsysid.methods.get("nl2sq", plant=plant, random_state=0)
    model.fit(split.train, split.train_mask)
    summary = model.summary()
    for n, row in summary["parameters"].items():
        # the start is exactly 30 % off every parameter (perturbation_kind="sign")
        assert row["initial"] / row["true"] == pytest.approx(1.3) or row[
            "initial"
        ] / row["true"] == pytest.approx(0.7), n
        assert row["rel_error"] < 1e-3, (n, row)
    assert model.method_used_ == "lm"
    assert summary["method_used"] == "lm"
    assert model.n_ode_solves_ >= 1
    # one stacked integration per residual (+ at most one for the final Jacobian)
    assert model.n_ode_solves_ <= model.nfev_ + 1
    sim = model.simulate(split.test)
    assert sim.meta["status"] == "ok"
    err = sim.y[split.test_mask] - split.test.y[split.test_mask]
    assert np.sqrt(np.mean(err**2)) < 1e-3 * np.std(split.test.y)


def test_cstr_correlation_k0_E_over_R_is_reported():
    plant, split = prbs_data("cstr")
    model = NL2SQ(plant=plant, random_state=0).fit(split.train, split.train_mask)
    names = list(model.names_)
    c = model.correlation_[names.index("k0"), names.index("E_over_R")]
    # only k0 exp(-E/(R T)) over the visited temperatures is well determined
    assert abs(c) > 0.99
    assert max_rel_error(model, plant) < 1e-3


# --------------------------------------------------------------------------- seeds


def test_same_seed_same_parameters_bit_for_bit(he):
    plant, split = he
    a = NL2SQ(plant=plant, random_state=7).fit(split.train, split.train_mask)
    b = NL2SQ(plant=plant, random_state=7).fit(split.train, split.train_mask)
    assert a.params_ == b.params_
    assert a.initial_params_ == b.initial_params_
    assert a.n_ode_solves_ == b.n_ode_solves_
    assert np.array_equal(a.simulate(split.test).y, b.simulate(split.test).y)


def test_perturbation_is_exactly_plus_minus_30_percent(bio):
    plant, split = bio
    model = NL2SQ(plant=plant, random_state=3, n_starts=4, max_nfev=1)
    model.fit(split.train, split.train_mask)
    for row in model.starts_:
        for n, v in row["initial"].items():
            assert abs(v / plant.params[n] - 1.0) == pytest.approx(0.3)
    uni = NL2SQ(plant=plant, random_state=3, perturbation_kind="uniform", max_nfev=1)
    uni.fit(split.train, split.train_mask)
    ratios = [v / plant.params[n] for n, v in uni.initial_params_.items()]
    assert all(0.7 <= r <= 1.3 for r in ratios)


def test_multistart_returns_the_best_start(bio):
    plant, split = bio
    # a tight evaluation budget leaves the starts at different costs
    model = NL2SQ(plant=plant, random_state=1, n_starts=3, max_nfev=3)
    model.fit(split.train, split.train_mask)
    costs = [row["cost"] for row in model.starts_]
    assert len(costs) == 3
    assert len(set(costs)) > 1
    assert model.cost_ == min(costs)
    assert model.best_start_ == int(np.argmin(costs))
    assert model.params_ == model.starts_[model.best_start_]["final"]
    assert model.n_ode_solves_ == pytest.approx(
        sum(r["nfev"] for r in model.starts_), abs=3
    )


def test_initial_guess_overrides_the_perturbation(he):
    plant, split = he
    model = NL2SQ(plant=plant, initial_guess={"UA": 12.0}, random_state=0)
    model.fit(split.train, split.train_mask)
    assert model.initial_params_ == {"UA": 12.0}
    assert max_rel_error(model, plant) < 1e-3


# --------------------------------------------------------------------------- methods


def test_bounds_switch_to_trf_and_are_recorded(he):
    plant, split = he
    model = NL2SQ(plant=plant, bounds="metadata", random_state=0)
    model.fit(split.train, split.train_mask)
    assert model.method_used_ == "trf"
    assert model.summary()["method_used"] == "trf"
    assert max_rel_error(model, plant) < 1e-3
    # an upper bound below the truth holds
    capped = NL2SQ(plant=plant, bounds={"UA": (1.0, 8.0)}, initial_guess={"UA": 6.0})
    capped.fit(split.train, split.train_mask)
    assert capped.method_used_ == "trf"
    assert capped.params_["UA"] <= 8.0
    assert capped.params_["UA"] == pytest.approx(8.0, rel=1e-3)


def test_lm_with_bounds_is_an_error(he):
    plant, split = he
    with pytest.raises(IdentificationError, match="'lm' does not support bounds"):
        NL2SQ(plant=plant, bounds="metadata", method="lm").fit(split.train)


def test_finite_difference_jacobian_option_counts_more_solves(bio):
    plant, split = bio
    ours = NL2SQ(plant=plant, random_state=0).fit(split.train, split.train_mask)
    fd = NL2SQ(plant=plant, random_state=0, jacobian="2-point", diff_step=1e-4)
    fd.fit(split.train, split.train_mask)
    assert max_rel_error(fd, plant) < 1e-3
    # p = 3: a difference Jacobian costs 3 extra integrations per iteration
    assert fd.n_ode_solves_ > 2 * ours.n_ode_solves_


@pytest.mark.parametrize("scheme", ["analytic", "central"])
def test_sensitivities_match_finite_differences(bio, scheme):
    plant, split = bio
    data = split.train
    names = plant.greybox_params
    theta = np.array([plant.params[n] for n in names])
    res = integrate_sensitivities(
        plant,
        names,
        data.t,
        data.u,
        data.x[0],
        dtheta_dq=theta,  # d theta / d log theta
        rtol=1e-10,
        atol=1e-12 * plant.scale,
        scheme=scheme,
    )
    assert res.status == "ok"
    C = plant.output_matrix()
    for j, n in enumerate(names):
        runs = []
        for sign in (1.0, -1.0):
            p = plant.replace(**{n: theta[j] * math.exp(sign * 1e-5)})
            x, status, _ = integrate_zoh(
                p.rhs,
                data.t,
                data.u,
                data.x[0],
                jac=p.jacobian_x,
                rtol=1e-11,
                atol=1e-13 * p.scale,
            )
            assert status == "ok"
            runs.append(x @ C.T)
        fd = (runs[0] - runs[1]) / 2e-5
        sens = res.S[:, :, j] @ C.T
        assert np.max(np.abs(sens - fd)) < 1e-5 * np.max(np.abs(fd)), n


def test_parameter_derivative_mixes_closed_form_and_differences():
    """``analytic``: the closed form where the plant has one, forward differences for the
    rest (distillation ``zF``), each column in the order of ``names``."""
    plant = nlsysid.plants.get("distillation")
    x = np.asarray(plant.x0, dtype=float) + 0.02 * np.arange(plant.n_states)
    u = np.asarray(plant.u_nom, dtype=float)
    f0 = plant.rhs(0.0, x, u)
    mixed = ParameterDerivative(plant, ("zF", "alpha", "MT"))(0.0, x, u, f0)
    fd = ParameterDerivative(plant, ("zF",), "forward")(0.0, x, u, f0)
    closed = plant.rhs_param_derivative(x, u, f0, ("alpha", "MT"))
    assert np.array_equal(mixed[:, :1], fd)
    assert np.array_equal(mixed[:, 1:], closed)
    # and the closed form agrees with central differences of the same columns
    central = ParameterDerivative(plant, ("alpha", "MT"), "central")(0.0, x, u, f0)
    np.testing.assert_allclose(closed, central, rtol=1e-7, atol=1e-12)
    with pytest.raises(ValueError, match="scheme"):
        ParameterDerivative(plant, ("alpha",), "complex")
    # no parameter (only initial states estimated): an empty forcing, any plant
    assert ParameterDerivative(plant, ())(0.0, x, u, f0).shape == (plant.n_states, 0)


# --------------------------------------------------------------------------- contract


def test_summary_has_values_units_errors_and_is_json(he):
    plant, split = he
    model = NL2SQ(plant=plant, random_state=0).fit(split.train, split.train_mask)
    s = model.summary()
    row = s["parameters"]["UA"]
    assert set(row) >= {"value", "std_error", "unit", "true", "rel_error", "initial"}
    assert row["unit"] == "Btu/(min °F)"
    assert row["true"] == plant.UA
    assert s["n_ode_solves"] == model.n_ode_solves_
    json.dumps(s)
    assert model.n_warmup_ == 1
    assert model.complexity() == 1


def test_standard_errors_cover_the_error_with_noise(he):
    plant, split = he
    rng = np.random.default_rng(5)
    noisy = split.train.with_(
        y=split.train.y + 0.05 * rng.standard_normal(split.train.y.shape)
    )
    model = NL2SQ(plant=plant, random_state=0).fit(noisy, split.train_mask)
    se = model.std_errors_["UA"]
    assert 0 < se < 0.01 * plant.UA
    assert abs(model.params_["UA"] - plant.UA) < 5 * se


def test_estimate_initial_state_for_output_only_data(he):
    plant, split = he
    data = split.train
    measured = Trajectory(t=data.t, u=data.u, y=data.y)  # no states
    wrong_x0 = plant.replace(x0=(100.0, 140.0))
    model = NL2SQ(plant=wrong_x0, estimate_x0=True, random_state=0).fit(measured)
    assert abs(model.params_["UA"] / plant.UA - 1) < 1e-3
    np.testing.assert_allclose(model.x0_, data.x[0], rtol=1e-3)
    assert model.complexity() == 3
    assert set(model.summary()["x0"]) == {"Tco", "Tpo"}
    sim = model.simulate(measured)  # a record without states starts from x0_
    assert sim.meta["status"] == "ok"
    assert np.max(np.abs(sim.y - data.y)) < 1e-2


# --------------------------------------------------------------------------- bad input


@dataclass(frozen=True, kw_only=True)
class Runaway(Plant):
    """dx/dt = a x^2 - b x + u: blows up in finite time when a is too large."""

    state_names: ClassVar[tuple[str, ...]] = ("x",)
    state_units: ClassVar[tuple[str, ...]] = ("-",)
    input_names: ClassVar[tuple[str, ...]] = ("u",)
    input_units: ClassVar[tuple[str, ...]] = ("-",)
    output_states: ClassVar[tuple[int, ...]] = (0,)
    time_unit: ClassVar[str] = "s"
    greybox_params: ClassVar[tuple[str, ...]] = ("a", "b")

    a: float = param(0.1, unit="-", provenance="chosen", bounds=(0, math.inf))
    b: float = param(1.0, unit="1/s", provenance="chosen", bounds=(0, math.inf))
    x0: tuple[float, ...] = (0.5,)
    u_init: tuple[float, ...] = (0.5,)
    u_nom: tuple[float, ...] = (0.5,)
    prbs_range: tuple[float, float] = (0.2, 0.8)
    dt: float = 0.05
    horizon: float = 10.0
    prbs_period: float = 1.0

    def rhs(self, t, x, u):
        return np.array([self.a * x[0] ** 2 - self.b * x[0] + u[0]])

    def jacobian(self, x, u):
        return np.array([[2 * self.a * x[0] - self.b]]), np.array([[1.0]])


# set after the class body so that the toy plant stays out of the plant registry
Runaway.name = "runaway_toy"


@dataclass(frozen=True, kw_only=True)
class NoGreyBox(Runaway):
    greybox_params: ClassVar[tuple[str, ...]] = ()


@pytest.fixture(scope="module")
def toy() -> tuple[Plant, Trajectory]:
    plant = Runaway()
    data = simulate_excitation(plant, PRBS(), rng=np.random.default_rng(0), rtol=1e-10)
    return plant, data


def test_user_plant_and_blow_up_trial_does_not_crash(toy):
    plant, data = toy
    # a = 2 blows up within the record: the samples after the blow-up get the penalty
    bad = NL2SQ(plant=plant, initial_guess={"a": 2.0, "b": 1.0}, max_nfev=10).fit(data)
    assert np.isfinite(bad.cost_)
    assert bad.summary()["parameters"]["a"]["value"] > 0
    diverged = bad.simulate(data)
    assert diverged.meta["status"] in ("ok", "diverged")
    good = NL2SQ(plant=plant, random_state=0).fit(data)
    assert max_rel_error(good, plant) < 1e-3
    blown = good.plant_.replace(a=5.0)
    model = NL2SQ(plant=blown, initial_guess={"a": 5.0, "b": 1.0}, max_nfev=1).fit(data)
    sim = model.simulate(data)
    assert sim.meta["status"] == "diverged"
    assert not np.all(np.isfinite(sim.y))


def test_plant_none_is_an_error(toy):
    _, data = toy
    with pytest.raises(IdentificationError, match="needs the plant"):
        NL2SQ().fit(data)


def test_plant_without_greybox_parameters_is_an_error(toy):
    _, data = toy
    with pytest.raises(IdentificationError, match="no grey-box parameters"):
        NL2SQ(plant=NoGreyBox()).fit(data)


def test_unknown_parameter_is_named(toy):
    plant, data = toy
    with pytest.raises(IdentificationError, match="'k_bogus'"):
        NL2SQ(plant=plant, params=["a", "k_bogus"]).fit(data)


def test_fewer_samples_than_parameters(toy):
    plant, data = toy
    mask = np.zeros(data.n_samples, dtype=bool)
    mask[[3, 9]] = True  # 2 samples for 2 parameters + 1 initial state
    with pytest.raises(
        IdentificationError, match="fewer training samples than parameters"
    ):
        NL2SQ(plant=plant, estimate_x0=True).fit(data, mask)


def test_bad_settings_are_errors(toy):
    plant, data = toy
    with pytest.raises(IdentificationError, match="jacobian"):
        NL2SQ(plant=plant, jacobian="autodiff").fit(data)
    with pytest.raises(IdentificationError, match="bounds"):
        NL2SQ(plant=plant, bounds="tight").fit(data)
    with pytest.raises(IdentificationError, match="initial_guess"):
        NL2SQ(plant=plant, initial_guess={"c": 1.0}).fit(data)
    with pytest.raises(IdentificationError, match="perturbation"):
        NL2SQ(plant=plant, perturbation=1.5).fit(data)
    with pytest.raises(IdentificationError, match=r"rhs_difference.*analytic"):
        NL2SQ(plant=plant, rhs_difference="complex").fit(data)


def test_rules_across_settings_need_no_data(toy):
    """What ties settings together (or to the plant) fails in check_params, before data."""
    plant, _ = toy
    with pytest.raises(IdentificationError, match="'lm' does not support bounds"):
        NL2SQ(bounds="metadata", method="lm").check_params()
    with pytest.raises(IdentificationError, match=r"^nl2sq: initial_guess a = -1 lies"):
        NL2SQ(plant=plant, initial_guess={"a": -1.0}).check_params()
    with pytest.raises(IdentificationError, match=r"^nl2sq: bounds of 'a' must have"):
        NL2SQ(plant=plant, bounds={"a": (2.0, 1.0)}).check_params()
    with pytest.raises(IdentificationError, match=r"^nl2sq: params names 'k_bogus'"):
        NL2SQ(plant=plant, params="k_bogus").check_params()
    # what YAML may give: a whole float as a count, a tolerance of 0 with trf
    NL2SQ(plant=plant, n_starts=2.0, method="trf", gtol=0.0).check_params()


def test_wrong_input_count_is_an_error(toy):
    plant, data = toy
    two = data.with_(u=np.column_stack([data.u, data.u]))
    with pytest.raises(IdentificationError, match="input"):
        NL2SQ(plant=plant).fit(two)


# --------------------------------------------------------------------------- stop rules


def test_the_evaluation_budget_is_a_count():
    from nlsysid.identify.nl2sq.budget import EVALS_FIXED, BudgetStop, IntegrationBudget

    budget = IntegrationBudget(evals_per_sample=3, max_seconds=None).arm(10)
    for _ in range(EVALS_FIXED + 30):
        budget.charge()
    with pytest.raises(BudgetStop, match="evaluation budget"):
        budget.charge()
    assert budget.stopped_by == "count"
    assert budget.arm(10).stopped_by is None and budget.n_evals == 0


def test_the_wall_clock_is_off_by_default_and_a_firing_is_tallied_and_tagged(he):
    plant, split = he
    est = NL2SQ(plant, random_state=0)
    assert est.max_seconds is None and est.max_rhs_evals_per_sample == 200
    est.fit(split.train, split.train_mask)
    assert est.n_clock_stops_ == 0 and est.n_count_stops_ == 0
    assert est.run_tags() == {}
    assert est.extra_metrics() == {"fit/count_stops": 0.0, "fit/clock_stops": 0.0}
    cut = NL2SQ(plant, random_state=0, max_seconds=1e-9).fit(
        split.train, split.train_mask
    )
    assert cut.n_clock_stops_ == cut.n_ode_solves_ > 0  # every integration cut
    assert cut.run_tags() == {"clock_stop": "true"}
    assert cut.extra_metrics()["fit/clock_stops"] == cut.n_clock_stops_
    assert cut.summary()["clock_stops"] == cut.n_clock_stops_


def test_a_spent_evaluation_budget_counts_as_a_blow_up(he, monkeypatch):
    from nlsysid.identify.nl2sq import budget

    plant, split = he
    # one evaluation per sample and no fixed allowance: the integrations need more
    est = NL2SQ(plant, random_state=0, max_rhs_evals_per_sample=None)
    est.fit(split.train, split.train_mask)
    monkeypatch.setattr(budget, "EVALS_FIXED", 0)
    tight = NL2SQ(plant, random_state=0, max_rhs_evals_per_sample=1)
    tight.fit(split.train, split.train_mask)
    assert tight.n_count_stops_ > 0 and tight.n_clock_stops_ == 0
    assert tight.run_tags() == {}
    assert tight.params_ != est.params_
