"""ARX baseline (the linear F of Eq. 27) and the shared NARX regressors (narx_data)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nlsysid import protocols
from nlsysid.data import Trajectory, TrajectoryError
from nlsysid.identify.arx import ARX
from nlsysid.identify.base import IdentificationError
from nlsysid.identify.narx_data import (
    Lags,
    input_regressors,
    output_regressors,
    pair_mask,
    validation_split,
)
from nlsysid.identify.structure import lag_candidates
from nlsysid.metrics import evaluate
from nlsysid.signals import PRBS
from nlsysid.simulate import simulate_excitation


@pytest.fixture
def first_order_data(first_order):
    """Two PRBS realisations of dx/dt = -a x + b u: exactly ARX(1, 1) under ZOH."""
    train = simulate_excitation(
        first_order, PRBS(), rng=np.random.default_rng(0), rtol=1e-12
    )
    test = simulate_excitation(
        first_order, PRBS(), rng=np.random.default_rng(1), rtol=1e-12
    )
    return first_order, train, test


# ---------------------------------------------------------------------- regressors


def test_regressors_lag_major_with_delay():
    y = np.arange(10.0)[:, None]
    u = 100 + np.arange(10.0)[:, None]
    phi_y = output_regressors(y, 2)
    assert np.isnan(phi_y[:2]).any() and not np.isnan(phi_y[2:]).any()
    np.testing.assert_array_equal(phi_y[5], [4.0, 3.0])  # y(t-1), y(t-2)
    np.testing.assert_array_equal(input_regressors(u, 2, 1)[5], [104.0, 103.0])
    np.testing.assert_array_equal(input_regressors(u, 2, 0)[5], [105.0, 104.0])


def test_lags_validate_and_max_lag():
    assert Lags(3, 2, 1).max_lag == 3
    assert Lags(1, 3, 1).max_lag == 3
    assert Lags(1, 3, 0).max_lag == 2
    assert Lags(1, 2, 4).max_lag == 5  # u(t-4), u(t-5)
    for bad in ({"na": 0, "nb": 1}, {"na": 1, "nb": 0}, {"na": 1, "nb": 1, "nk": -1}):
        with pytest.raises(IdentificationError):
            Lags(**bad)


def test_input_regressors_with_a_dead_time():
    u = 100 + np.arange(10.0)[:, None]
    phi = input_regressors(u, 2, 4)
    assert np.isnan(phi[:4, 0]).all() and np.isnan(phi[:5, 1]).all()
    np.testing.assert_array_equal(phi[7], [103.0, 102.0])
    # a delay as long as the record: the column stays NaN (no error)
    assert np.isnan(input_regressors(u[:3], 2, 4)).all()


def test_pair_mask_needs_target_and_lagged_outputs_in_training():
    """Paper protocol: a pair is used only if y(t) and y(t-1..t-na) are training samples."""
    mask = np.array([1, 1, 1, 0, 1, 1, 1, 1, 0, 1], dtype=bool)
    ok = pair_mask(mask, Lags(2, 1))
    np.testing.assert_array_equal(np.flatnonzero(ok), [2, 6, 7])


def test_validation_split_partitions_training_samples():
    mask = np.zeros(100, dtype=bool)
    mask[::2] = True
    fit, val = validation_split(mask, 0.2, "end")
    assert not (fit & val).any() and np.array_equal(fit | val, mask)
    assert val.sum() == 10 and np.flatnonzero(val).min() > np.flatnonzero(fit).max()
    fit_r, val_r = validation_split(mask, 0.2, "random", np.random.default_rng(0))
    assert val_r.sum() == 10 and np.array_equal(fit_r | val_r, mask)
    with pytest.raises(IdentificationError, match="val_split"):
        validation_split(mask, 0.2, "middle")


def test_lag_candidates():
    assert lag_candidates(None, None, (1, 2)) == [(1, 1), (2, 2)]
    assert lag_candidates(2, None, (1, 3)) == [(2, 1), (2, 3)]
    assert lag_candidates(2, 3, (1,)) == [(2, 3)]


# ---------------------------------------------------------------------- ARX


def test_arx_recovers_sampled_first_order_plant_exactly(first_order_data):
    plant, train, test = first_order_data
    m = ARX(na=1, nb=1).fit(train)
    pc = m.physical_coefficients()
    e = math.exp(-plant.a * plant.dt)
    assert pc["A"][0, 0, 0] == pytest.approx(e, abs=1e-8)
    assert pc["B"][0, 0, 0] == pytest.approx(plant.b / plant.a * (1 - e), abs=1e-8)
    assert pc["c"][0] == pytest.approx(0.0, abs=1e-8)
    sim = m.simulate(test)
    assert sim.meta["status"] == "ok" and m.n_warmup_ == 1
    np.testing.assert_allclose(sim.y, test.y, atol=1e-7)
    assert "y(t-1)" in m.summary()["equation"] and m.complexity() == 3


def test_arx_identifies_a_dead_time_of_several_samples(dead_time_records):
    train, test = dead_time_records
    m = ARX(na=1, nb=1, nk=4).fit(train)
    pc = m.physical_coefficients()
    assert pc["A"][0, 0, 0] == pytest.approx(0.8, abs=1e-9)
    assert pc["B"][0, 0, 0] == pytest.approx(0.5, abs=1e-9)
    assert m.n_warmup_ == 4 and "u(t-4)" in m.summary()["equation"]
    sim = m.simulate(test)
    np.testing.assert_allclose(sim.y[4:], test.y[4:], atol=1e-8)
    # the default delay of one sample cannot explain it
    short = ARX(na=1, nb=1).fit(train)
    r = evaluate(test.y, short.simulate(test).y, n_warmup=4)["rmse"]
    assert r > 100 * evaluate(test.y, sim.y, n_warmup=4)["rmse"]
    with pytest.raises(IdentificationError, match="fewer training samples"):
        ARX(na=1, nb=1, nk=500).fit(train)


def test_arx_one_step_prediction_and_grid(first_order_data):
    _, train, test = first_order_data
    m = ARX().fit(train)  # lags chosen on the validation block
    assert (m.na_, m.nb_) in [(1, 1), (2, 2), (3, 3)]
    assert m.n_warmup_ == max(m.na_, m.nb_)
    assert len(m.summary()["validation_grid"]) == 3
    pred = m.predict_one_step(test)
    np.testing.assert_allclose(pred, test.y, atol=1e-6)


def test_arx_paper_mask(first_order_data):
    _, train, _ = first_order_data
    split = protocols.get("paper").split(train, None, np.random.default_rng(0))
    m = ARX(na=2, nb=2).fit(split.train, split.train_mask)
    assert m.n_pairs_ == pair_mask(split.train_mask, Lags(2, 2)).sum()
    sim = m.simulate(split.test)
    r = evaluate(split.test.y, sim.y, split.test_mask, n_warmup=m.n_warmup_)
    assert r["rmse"] < 1e-5


def test_arx_diverged_is_a_result(first_order_data):
    _, train, test = first_order_data
    m = ARX(na=1, nb=1).fit(train)
    m.coef_[0, 0] = 1.5  # |pole| > 1 in standardised units: an unstable recursion
    sim = m.simulate(test)
    assert sim.meta["status"] == "diverged"
    assert "sample" in sim.meta["message"]
    assert evaluate(test.y, sim.y, n_warmup=m.n_warmup_)["rmse"] == math.inf


def test_arx_bad_input(first_order_data):
    _, train, test = first_order_data
    with pytest.raises(IdentificationError, match="mismatched lengths"):
        ARX(na=1, nb=1).fit(train, np.ones(train.n_samples - 1, dtype=bool))
    with pytest.raises(
        IdentificationError, match=r"shape \(\d+, 1\); it must be one-dim"
    ):
        ARX(na=1, nb=1).fit(train, np.ones((train.n_samples, 1), dtype=bool))
    with pytest.raises(IdentificationError, match=r"must be boolean, .*an index array"):
        ARX(na=1, nb=1).fit(train, np.arange(10, 40))
    bad = Trajectory(
        t=train.t, u=train.u, y=np.where(train.t > 1, np.nan, 0.0), allow_nonfinite=True
    )
    with pytest.raises(IdentificationError, match="NaN"):
        ARX(na=1, nb=1).fit(bad)
    with pytest.raises(TrajectoryError, match="mismatched"):
        Trajectory(t=train.t, u=train.u[:-1], y=train.y)
    with pytest.raises(IdentificationError, match="fewer training samples"):
        ARX(na=3, nb=3).fit(train[:6])
    m = ARX(na=1, nb=1).fit(train)
    with pytest.raises(IdentificationError, match="sample time"):
        m.simulate(test.with_(t=test.t * 2))
