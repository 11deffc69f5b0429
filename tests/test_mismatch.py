"""Model mismatch for NL2SQ (nlsysid.mismatch): the simplified mechanisms, the wrong
parameter, and the errors for names that do not exist."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_nl2sq import prbs_data

import nlsysid
from nlsysid.identify.base import IdentificationError
from nlsysid.metrics import evaluate
from nlsysid.mismatch import (
    MECHANISMS,
    LinearArrheniusCSTR,
    MismatchError,
    mechanisms,
    mismatched_plant,
)


@pytest.fixture(scope="module")
def cstr_fits():
    """The CSTR's short PRBS record, and the test RMSE of NL2SQ's free run with the
    true model and with each kind of mismatch."""
    plant, split = prbs_data("cstr")
    out = {}
    for label, kw in {
        "true": {},
        "linear_arrhenius": {"mechanism": "linear_arrhenius"},
        "minus_dH x1.2": {"mismatch_param": "minus_dH", "mismatch_factor": 1.2},
    }.items():
        est = nlsysid.methods.get("nl2sq", plant=plant, random_state=0, **kw)
        est.fit(split.train, split.train_mask)
        sim = est.simulate(split.test)
        out[label] = (est, evaluate(split.test.y, sim.y, split.test_mask)["rmse"])
    return plant, out


def test_a_mismatched_model_fits_the_cstr_worse_than_the_true_one(cstr_fits):
    _, fits = cstr_fits
    true = fits["true"][1]
    assert true < 1e-4
    for label in ("linear_arrhenius", "minus_dH x1.2"):
        rmse = fits[label][1]
        assert not math.isfinite(rmse) or rmse > 100 * true, (label, rmse, true)


def test_the_fitted_model_is_the_mismatched_one(cstr_fits):
    plant, fits = cstr_fits
    est = fits["linear_arrhenius"][0]
    assert isinstance(est.plant_, LinearArrheniusCSTR)
    assert est.summary()["model_mismatch"]["mechanism"] == "linear_arrhenius"
    wrong = fits["minus_dH x1.2"][0]
    assert wrong.plant_.minus_dH == pytest.approx(1.2 * plant.minus_dH)
    assert wrong.plant.minus_dH == plant.minus_dH  # the injected plant is untouched


def test_linearised_arrhenius_equals_the_true_one_at_the_operating_point():
    plant = nlsysid.plants.get("cstr")
    model = mismatched_plant(plant, mechanism="linear_arrhenius")
    x_op = plant.steady_state(plant.u_nom)
    assert model.T_op == pytest.approx(x_op[1])
    u = np.asarray(plant.u_nom, dtype=float)
    np.testing.assert_allclose(
        model.rhs(0.0, x_op, u), plant.rhs(0.0, x_op, u), rtol=1e-12, atol=1e-12
    )
    assert model.arrhenius_factor(model.T_op) == pytest.approx(
        math.exp(-plant.E_over_R / model.T_op), rel=1e-14
    )
    # away from it the tangent differs from the exponential (it is convex)
    hot = x_op + np.array([0.0, 10.0])
    assert not np.allclose(model.rhs(0.0, hot, u), plant.rhs(0.0, hot, u), rtol=1e-3)


@pytest.mark.parametrize("name", sorted(MECHANISMS))
def test_every_simplified_plant_has_a_consistent_jacobian(name):
    plant = nlsysid.plants.get(name)
    rng = np.random.default_rng(0)
    x = np.asarray(plant.x0, dtype=float) * (
        1 + 0.02 * rng.standard_normal(plant.n_states)
    )
    u = np.asarray(plant.u_nom, dtype=float)
    for mech in mechanisms(plant):
        model = mismatched_plant(plant, mechanism=mech)
        assert model.name == plant.name  # not a new registry entry
        jx, ju = model.jacobian(x, u)
        fx, fu = model.jacobian_fd(x, u)
        scale = max(np.abs(fx).max(), 1e-12)
        np.testing.assert_allclose(jx, fx, atol=1e-6 * scale, err_msg=mech)
        np.testing.assert_allclose(ju, fu, atol=1e-6 * max(np.abs(fu).max(), 1e-9))
        # the mechanism changes the equations
        assert not np.allclose(model.rhs(0.0, x, u), plant.rhs(0.0, x, u), rtol=1e-9)


def test_monod_drops_the_inhibition_constant_from_the_estimate():
    plant = nlsysid.plants.get("bioreactor")
    model = mismatched_plant(plant, mechanism="monod")
    assert model.greybox_params == ("mu_max", "Km")
    assert plant.greybox_params == ("mu_max", "Km", "K1")


def test_the_defaults_fit_the_injected_plant_itself():
    plant = nlsysid.plants.get("cstr")
    est = nlsysid.methods.get("nl2sq", plant=plant)
    assert est.model_plant() is plant
    assert mismatched_plant(plant) is plant


@pytest.mark.parametrize(
    ("kw", "field", "allowed"),
    [
        ({"mechanism": "monod"}, "mechanism", "linear_arrhenius"),
        ({"mismatch_param": "hA"}, "mismatch_param", "minus_dH"),  # hA is estimated
        ({"mismatch_param": "nope"}, "mismatch_param", "minus_dH"),
    ],
)
def test_unknown_names_raise_one_line_naming_the_field(kw, field, allowed):
    plant, split = prbs_data("cstr")
    est = nlsysid.methods.get("nl2sq", plant=plant, **kw)
    with pytest.raises(IdentificationError) as err:
        est.fit(split.train, split.train_mask)
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(f"nl2sq: {field}:") and allowed in msg


def test_mismatched_plant_refuses_unknown_names():
    plant = nlsysid.plants.get("heat_exchanger")
    with pytest.raises(MismatchError, match=r"mechanism: 'linear_vle'.*allowed: amtd"):
        mismatched_plant(plant, mechanism="linear_vle")
    with pytest.raises(MismatchError, match=r"mismatch_param: 'alpha'.*allowed: .*UA"):
        mismatched_plant(plant, param="alpha", factor=1.2)
