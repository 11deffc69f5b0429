"""Plain SINDYc baseline: polynomial library, the pipeline shared with kSINDYc."""

from __future__ import annotations

import numpy as np
import pysindy as ps
import pytest

import nlsysid
from nlsysid import protocols
from nlsysid.identify.base import IdentificationError
from nlsysid.identify.ksindyc import KSINDYc
from nlsysid.identify.libraries import Monomials, polynomial_combos
from nlsysid.identify.sindy import SINDyBase
from nlsysid.identify.sindyc import SINDYc
from nlsysid.metrics import evaluate
from nlsysid.signals import PRBS
from nlsysid.simulate import simulate_excitation


def prbs_data(name: str, seed: int = 0, **kw):
    plant = nlsysid.plants.get(name)
    rng = np.random.default_rng(seed)
    return plant, simulate_excitation(plant, PRBS(), rng=rng, **kw), rng


def test_shares_the_pipeline_with_ksindyc():
    assert issubclass(SINDYc, SINDyBase) and issubclass(KSINDYc, SINDyBase)
    assert SINDYc._fit is KSINDYc._fit and SINDYc._simulate is KSINDYc._simulate
    assert SINDYc.requires_states and nlsysid.methods.get_class("sindyc") is SINDYc


@pytest.mark.parametrize("degree", [2, 3])
def test_polynomial_library_matches_pysindy(degree):
    plant, data, _ = prbs_data("cstr")
    model = SINDYc(plant=plant, degree=degree, threshold=1.0).fit(data)
    lib = ps.PolynomialLibrary(degree=degree).fit(np.hstack([data.x, data.u]))
    assert model.feature_names_ == lib.get_feature_names(["Ca", "T", "qc"])
    assert not any("exp" in n for n in model.feature_names_)  # no key terms
    mono = Monomials(polynomial_combos(lib), 3)
    np.testing.assert_allclose(
        mono(np.hstack([data.x, data.u])),
        np.asarray(lib.transform(np.hstack([data.x, data.u]))),
        rtol=1e-14,
    )


@pytest.mark.parametrize("degree", [2, 3])
def test_works_on_the_cstr_under_the_paper_protocol(degree):
    plant, data, rng = prbs_data("cstr")
    split = protocols.get("paper").split(data, None, rng)
    model = SINDYc(plant=plant, degree=degree).fit(split.train, split.train_mask)
    sim = model.simulate(split.test)
    ev = evaluate(split.test.y, sim.y, split.test_mask, n_warmup=model.n_warmup_)
    assert sim.meta["status"] == "ok" and np.isfinite(ev["rmse"]) and ev["nrmse"] < 0.5
    assert model.summary()["method"] == "sindyc" and model.complexity() > 0


def test_without_a_plant_names_and_outputs_come_from_the_data():
    _, data, _ = prbs_data("bioreactor")
    model = SINDYc(threshold=0.5).fit(data)
    assert model.feature_names_[:4] == ["1", "x0", "x1", "u0"]
    assert model.output_states_ == (0,)
    assert model.summary()["equations"][0].startswith("dx0/dt =")
    sim = model.simulate(data)
    assert sim.y.shape == data.y.shape


@pytest.mark.timeout(120)
def test_divergent_model_is_reported():
    plant, data, _ = prbs_data("bioreactor")
    model = SINDYc(plant=plant, threshold=1.0).fit(data)
    model.coef_[0, model.feature_names_.index("X^2")] = (
        5.0  # dX/dt += 5 X^2: finite-time blow-up
    )
    sim = model.simulate(data)
    assert sim.meta["status"] == "diverged"
    assert evaluate(data.y, sim.y, n_warmup=1)["rmse"] == np.inf


def test_bad_degree_and_too_few_samples():
    plant, data, _ = prbs_data("cstr")
    with pytest.raises(IdentificationError, match="degree must be"):
        SINDYc(plant=plant, degree=0).fit(data)
    mask = np.zeros(data.n_samples, bool)
    mask[:15] = True  # 15 samples for the 20 columns of degree 3 over (Ca, T, qc)
    with pytest.raises(IdentificationError, match="fewer training samples"):
        SINDYc(plant=plant, degree=3).fit(data, mask)


def test_same_seed_same_result():
    runs = []
    for _ in range(2):
        plant, data, rng = prbs_data("heat_exchanger", seed=4)
        split = protocols.get("paper").split(data, None, rng)
        model = SINDYc(plant=plant).fit(split.train, split.train_mask)
        runs.append(
            (
                model,
                evaluate(
                    split.test.y,
                    model.simulate(split.test).y,
                    split.test_mask,
                    n_warmup=1,
                ),
            )
        )
    assert runs[0][1] == runs[1][1]
    np.testing.assert_array_equal(runs[0][0].coef_, runs[1][0].coef_)
