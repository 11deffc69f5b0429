"""N3ARX (paper §3.3, Eq. 27): one-hidden-layer ReLU NARX, seeded, CPU torch.

Fast tests use short epochs and a one-point grid; the full-default comparison with ARX on
all five paper plants is marked slow.
"""

from __future__ import annotations

import math
import pickle
import time

import numpy as np
import pytest
import torch

import nlsysid
from nlsysid import protocols
from nlsysid.data import Trajectory, TrajectoryError
from nlsysid.identify.arx import ARX
from nlsysid.identify.base import IdentificationError
from nlsysid.identify.n3arx import N3ARX, check_torch_version, n_weights
from nlsysid.identify.narx_data import Lags
from nlsysid.metrics import evaluate
from nlsysid.signals import PRBS
from nlsysid.simulate import simulate_excitation

#: small, fast settings (one grid point, few epochs)
FAST = {"lag_grid": (3,), "width_grid": (16,), "epochs": 100}

#: plants expected to lose to ARX at seed 0 (none: the slow test asserts a strict win on
#: every paper plant; bench/RESULTS.md has the ratios over seeds)
SLOW_XFAIL: dict[str, str] = {}


def holdout(name: str, seed: int = 0) -> protocols.Split:
    """Train on one PRBS realisation, test on a fresh seed (the holdout protocol)."""
    plant = nlsysid.plants.get(name)
    train = simulate_excitation(plant, PRBS(), rng=np.random.default_rng(seed))
    fresh = simulate_excitation(plant, PRBS(), rng=np.random.default_rng(seed + 1))
    return protocols.get("holdout").split(train, fresh, np.random.default_rng(seed))


def free_run_rmse(model, split: protocols.Split) -> float:
    sim = model.simulate(split.test)
    return evaluate(split.test.y, sim.y, split.test_mask, n_warmup=model.n_warmup_)[
        "rmse"
    ]


def compare_with_arx(name: str, **kw) -> tuple[float, float, N3ARX]:
    split = holdout(name)
    m = N3ARX(random_state=0, **kw).fit(split.train, split.train_mask)
    arx = ARX(na=m.na_, nb=m.nb_, nk=m.nk_).fit(split.train, split.train_mask)
    return free_run_rmse(m, split), free_run_rmse(arx, split), m


@pytest.fixture(scope="module")
def bio_split() -> protocols.Split:
    return holdout("bioreactor")


@pytest.fixture(scope="module")
def bio_model(bio_split) -> N3ARX:
    return N3ARX(random_state=0, lag_grid=(2,), width_grid=(8,), epochs=20).fit(
        bio_split.train, bio_split.train_mask
    )


# ---------------------------------------------------------------------- accuracy


@pytest.mark.parametrize("name", ["bioreactor", "three_tank"])
def test_beats_arx_fast(name):
    """Short training (FAST) on two plants where the margin is wide at seed 0."""
    n3, arx, m = compare_with_arx(name, **FAST)
    print(f"{name}: N3ARX {n3:.4g} vs ARX({m.na_},{m.nb_}) {arx:.4g} ({n3 / arx:.2f}x)")
    assert n3 < arx


@pytest.mark.slow
@pytest.mark.parametrize("name", nlsysid.plants.PAPER_PLANTS)
def test_beats_arx_every_paper_plant(name, request):
    if name in SLOW_XFAIL:
        request.applymarker(pytest.mark.xfail(reason=SLOW_XFAIL[name], strict=False))
    n3, arx, m = compare_with_arx(name)
    print(
        f"{name}: N3ARX({m.na_},{m.nb_},w{m.width_}) {n3:.5g} vs ARX {arx:.5g} "
        f"({n3 / arx:.3f}x)"
    )
    assert n3 < arx


def test_paper_mask_and_black_box(bio_split):
    """Random 70 % mask; plant=None (only u and y are used)."""
    split = protocols.get("paper").split(
        bio_split.train, None, np.random.default_rng(3)
    )
    m = N3ARX(plant=None, random_state=0, lag_grid=(2,), width_grid=(8,), epochs=10)
    m.fit(split.train, split.train_mask)
    sim = m.simulate(split.test)
    assert sim.meta["status"] == "ok"
    np.testing.assert_array_equal(sim.y[: m.n_warmup_], split.test.y[: m.n_warmup_])
    r = evaluate(split.test.y, sim.y, split.test_mask, n_warmup=m.n_warmup_)
    assert np.isfinite(r["rmse"])
    # one-step pairs need the target and both lagged outputs to be training samples
    assert m.grid_[0]["n_pairs"] < 0.7**3 * split.train.n_samples


def test_summary_and_complexity(bio_model, bio_split):
    s = bio_model.summary()
    for key in ("na", "nb", "nk", "width", "n_weights", "validation_grid", "epochs"):
        assert key in s
    assert s["n_weights"] == bio_model.complexity()
    assert bio_model.complexity() == n_weights(Lags(2, 2), 8, 1, 1, linear_term=True)
    assert bio_model.n_warmup_ == 2 and s["activation"] == "relu"
    assert s["validation_grid"][0]["status"] == "ok"
    pred = bio_model.predict_one_step(bio_split.test)
    assert pred.shape == bio_split.test.y.shape


def test_finetune_reports_both_errors(bio_split):
    m = N3ARX(
        random_state=0,
        lag_grid=(2,),
        width_grid=(8,),
        epochs=10,
        finetune_steps=4,
        finetune_horizon=10,
        finetune_batch=4,
    ).fit(bio_split.train, bio_split.train_mask)
    s = m.summary()
    assert s["finetune"]["steps"] == 4
    assert s["val_rmse_one_step_trained"] is not None
    assert s["val_rmse_finetuned"] <= s["val_rmse_one_step_trained"]


def test_nk0_and_level_form(bio_split):
    m = N3ARX(
        random_state=1,
        na=1,
        nb=2,
        nk=0,
        width=4,
        epochs=5,
        increment=False,
        linear_term=False,
    ).fit(bio_split.train, bio_split.train_mask)
    assert m.n_warmup_ == 1
    assert m.complexity() == n_weights(Lags(1, 2, 0), 4, 1, 1, linear_term=False)
    assert m.simulate(bio_split.test).y.shape == bio_split.test.y.shape


def test_a_dead_time_of_several_samples(dead_time_records):
    """y(t) = 0.8 y(t-1) + 0.5 u(t-4): with nk = 4 the network's linear start is the
    exact ARX, so the free run reproduces a fresh record; the warm-up covers the delay."""
    train, test = dead_time_records
    m = N3ARX(random_state=0, na=1, nb=1, nk=4, width=4, epochs=8).fit(train)
    assert m.n_warmup_ == 4 and "u(t-4" in m.summary()["regressor"]
    sim = m.simulate(test)
    assert sim.meta["status"] == "ok"
    assert evaluate(test.y, sim.y, n_warmup=4)["rmse"] < 1e-3 * test.y.std()


def test_multi_output():
    """Two outputs, two inputs: the MIMO recursion runs."""
    rng = np.random.default_rng(0)
    n = 400
    t = np.arange(n) * 0.1
    u = np.repeat(rng.choice([-1.0, 1.0], size=(n // 20, 2)), 20, axis=0)
    y = np.zeros((n, 2))
    for k in range(1, n):
        y[k, 0] = 0.9 * y[k - 1, 0] + 0.1 * u[k - 1, 0] + 0.02 * y[k - 1, 1] ** 2
        y[k, 1] = 0.8 * y[k - 1, 1] + 0.2 * np.tanh(u[k - 1, 1])
    traj = Trajectory(t=t, u=u, y=y)
    m = N3ARX(random_state=0, na=1, nb=1, width=8, epochs=10).fit(traj)
    sim = m.simulate(traj)
    assert sim.y.shape == (n, 2) and sim.meta["status"] == "ok"
    assert np.all(np.isfinite(sim.y))


# ---------------------------------------------------------------------- robustness


def test_divergent_model_is_reported(bio_model, bio_split):
    m = pickle.loads(pickle.dumps(bio_model))
    # an unstable recursion: a large positive feedback on y(t-1) through the linear term
    m.weights_["L"][0, 0] = 50.0
    start = time.perf_counter()
    sim = m.simulate(bio_split.test)
    assert time.perf_counter() - start < 30  # bounded: the run stops at the bound
    assert sim.meta["status"] == "diverged"
    assert "100x the training output range" in sim.meta["message"]
    r = evaluate(bio_split.test.y, sim.y, n_warmup=m.n_warmup_)
    assert r["rmse"] == math.inf


def test_same_seed_same_metrics_other_seed_other_weights(bio_split):
    kw = {"lag_grid": (2,), "width_grid": (8,), "epochs": 8}
    a = N3ARX(random_state=7, **kw).fit(bio_split.train, bio_split.train_mask)
    b = N3ARX(random_state=7, **kw).fit(bio_split.train, bio_split.train_mask)
    c = N3ARX(random_state=8, **kw).fit(bio_split.train, bio_split.train_mask)
    for k in a.weights_:
        np.testing.assert_array_equal(a.weights_[k], b.weights_[k])
    ra = evaluate(bio_split.test.y, a.simulate(bio_split.test).y, n_warmup=a.n_warmup_)
    rb = evaluate(bio_split.test.y, b.simulate(bio_split.test).y, n_warmup=b.n_warmup_)
    assert ra == rb
    assert not np.array_equal(a.weights_["W1"], c.weights_["W1"])


@pytest.mark.parametrize("version", ["2.3.1", "2.2.0+cpu", "1.13.1", "nightly"])
def test_torch_older_than_2_4_is_refused_with_the_requirement(version):
    with pytest.raises(ImportError, match=r"torch >= 2\.4 .*found " + version[:3]):
        check_torch_version(version)


@pytest.mark.parametrize("version", ["2.4.0", "2.13.0+cpu", "2.10.1", "3.0.0a0"])
def test_torch_from_2_4_is_accepted(version):
    check_torch_version(version)
    check_torch_version(torch.__version__)


def test_fit_leaves_torch_state_alone(bio_split):
    threads = torch.get_num_threads()
    det = torch.are_deterministic_algorithms_enabled()
    rng_state = torch.random.get_rng_state().clone()
    N3ARX(random_state=0, na=1, nb=1, width=4, epochs=2).fit(bio_split.train)
    assert torch.get_num_threads() == threads
    assert torch.are_deterministic_algorithms_enabled() == det
    assert torch.equal(torch.random.get_rng_state(), rng_state)


def test_fit_restores_a_warn_only_deterministic_mode(bio_split):
    """The fit sets torch's deterministic flag itself; a caller's warn-only mode is
    back afterwards."""
    before = (
        torch.are_deterministic_algorithms_enabled(),
        torch.is_deterministic_algorithms_warn_only_enabled(),
    )
    torch.use_deterministic_algorithms(True, warn_only=True)
    try:
        N3ARX(random_state=0, na=1, nb=1, width=4, epochs=2).fit(bio_split.train)
        assert torch.are_deterministic_algorithms_enabled()
        assert torch.is_deterministic_algorithms_warn_only_enabled()
    finally:
        torch.use_deterministic_algorithms(before[0], warn_only=before[1])


def test_bad_input(bio_split):
    train = bio_split.train
    with pytest.raises(IdentificationError, match="mismatched lengths"):
        N3ARX(na=1, nb=1, width=4).fit(train, np.ones(train.n_samples + 3, dtype=bool))
    with pytest.raises(TrajectoryError, match="mismatched"):
        Trajectory(t=train.t, u=train.u, y=train.y[:-2])
    y_nan = train.y.copy()
    y_nan[10] = np.nan
    with pytest.raises(IdentificationError, match="NaN"):
        N3ARX(na=1, nb=1, width=4).fit(train.with_(y=y_nan, allow_nonfinite=True))
    # 40 samples (< 40 pairs) against 32 * 7 + 33 + 6 weights
    with pytest.raises(
        IdentificationError, match="fewer training samples than parameters"
    ):
        N3ARX(na=3, nb=3, width=32).fit(train[:40])
    with pytest.raises(IdentificationError, match="val_fraction"):
        N3ARX(val_fraction=0.0).fit(train)  # a grid needs a validation split
    with pytest.raises(IdentificationError, match="epochs"):
        N3ARX(na=1, nb=1, width=4, epochs=0).fit(train)
    m = N3ARX(random_state=0, na=1, nb=1, width=4, epochs=2).fit(train)
    with pytest.raises(IdentificationError, match="input"):
        m.simulate(train.with_(u=np.hstack([train.u, train.u])))


def test_coordinate_search_trains_lags_then_widths(bio_split):
    kw = {"lag_grid": (1, 2), "width_grid": (4, 8, 16), "epochs": 6, "patience": 4}
    coord = N3ARX(random_state=0, **kw).fit(bio_split.train, bio_split.train_mask)
    points = [(g["na"], g["width"]) for g in coord.grid_]
    # every lag at the middle width, then the other widths at the chosen lags
    assert points[:2] == [(1, 8), (2, 8)]
    assert sorted(points[2:]) == [(coord.na_, 4), (coord.na_, 16)]
    full = N3ARX(random_state=0, search="grid", **kw).fit(
        bio_split.train, bio_split.train_mask
    )
    assert len(full.grid_) == 6
    # a point's result does not depend on the search: same seed, same score
    by_point = {(g["na"], g["width"]): g["val_rmse"] for g in full.grid_}
    for g in coord.grid_:
        assert g["val_rmse"] == by_point[(g["na"], g["width"])]
    with pytest.raises(IdentificationError, match="search"):
        N3ARX(search="random", **kw).fit(bio_split.train, bio_split.train_mask)
