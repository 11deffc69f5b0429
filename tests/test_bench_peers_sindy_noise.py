"""The pysindy-vs-kSINDYc benchmark maps pysindy's coefficients onto ours exactly."""

import numpy as np
import pytest

import nlsysid
from bench.peers_sindy_noise import (
    check_order,
    make_model,
    physical_coef,
    tool_library,
    with_coef,
)
from nlsysid.signals import PRBS
from nlsysid.simulate import simulate_excitation

#: state scales far from 1 (CSTR: Ca ~ 0.1 mol/l, T ~ 440 K), so a lost scale shows
SCALE = np.array([0.02, 30.0])


@pytest.fixture(scope="module")
def fitted():
    plant = nlsysid.plants.get("cstr")
    data = simulate_excitation(plant, PRBS(), rng=np.random.default_rng(0))
    est = nlsysid.methods.get("ksindyc", plant=plant, threshold=0.1).fit(data)
    return plant, data, est


def _pysindy_model(tool, plant, data, est):
    lib = tool_library(tool, est, SCALE, data.t, 0)
    model = make_model(tool, 0.0, lib)
    names = [*plant.state_names, *plant.input_names]
    model.fit(data.x / SCALE, t=data.t, u=data.u, feature_names=names)
    return model


@pytest.mark.parametrize("tool", ["sfd", "weak"])
def test_feature_order_matches_ours(fitted, tool):
    plant, data, est = fitted
    check_order(est, _pysindy_model(tool, plant, data, est))


def test_check_order_rejects_other_columns(fitted):
    plant, data, est = fitted
    model = _pysindy_model("sfd", plant, data, est)
    other = with_coef(est, est.coef_)
    other.feature_names_ = list(reversed(est.feature_names_))
    with pytest.raises(AssertionError, match="not ours"):
        check_order(other, model)


def test_coefficients_round_trip(fitted):
    plant, data, est = fitted
    model = _pysindy_model("sfd", plant, data, est)
    # ours into pysindy (scaled states), then pysindy's back into ours
    model.optimizer.coef_ = est.coef_ / SCALE[:, None]
    idx = np.random.default_rng(1).choice(data.t.size, 25, replace=False)
    x, u = data.x[idx], data.u[idx]
    ours = est.predict_derivative(x, u)
    theirs = SCALE * np.asarray(model.predict(x / SCALE, u=u))
    np.testing.assert_allclose(theirs, ours, rtol=1e-10)
    back = with_coef(est, physical_coef(model, SCALE))
    np.testing.assert_allclose(back.coef_, est.coef_, rtol=1e-14)
    np.testing.assert_allclose(back.predict_derivative(x, u), ours, rtol=1e-12)
    assert back is not est and est.coef_ is not back.coef_
