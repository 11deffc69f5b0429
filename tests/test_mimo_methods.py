"""Every method on a 2x2 system with a known answer (issue 24, item 4).

ARX on data from a known discrete 2x2 ARX with cross terms and different orders per pair;
SINDYc, kSINDYc and NL2SQ on :class:`tests.mimo_plants.ToyMIMO`; N3ARX with two outputs
and lags per channel. Inputs are built per input column from SISO PRBS draws with
different seeds (until the PRBS takes per-input streams).
"""

from __future__ import annotations

import numpy as np
import pytest
from hydra.utils import instantiate

from nlsysid.config import ConfigError, build, compose
from nlsysid.data import Trajectory
from nlsysid.identify.arx import ARX
from nlsysid.identify.base import IdentificationError
from nlsysid.identify.ksindyc import KSINDYc
from nlsysid.identify.n3arx import N3ARX, PARAM_NAMES, free_run_sensitivity
from nlsysid.identify.narx_data import input_regressors
from nlsysid.identify.nl2sq import NL2SQ
from nlsysid.identify.sindyc import SINDYc
from nlsysid.metrics import evaluate
from nlsysid.signals import PRBS
from nlsysid.simulate import simulate, time_grid
from tests.mimo_plants import ToyMIMO
from tests.test_n3arx_finetune_lm import two_channel_record

# ------------------------------------------------------------------ a known 2x2 ARX

#: orders per pair, MATLAB arx's [na nb nk]: y1 has two own lags and one of y2; y2 only
#: its own lag; u2 reaches y1 after two samples, u1 reaches y2 over two lags from delay 2
NA = [[2, 1], [0, 1]]
NB = [[1, 1], [2, 1]]
NK = [[1, 2], [2, 1]]


def known_arx(n: int = 400, seed: int = 0) -> Trajectory:
    """``y1(t) = .5 y1(t-1) - .2 y1(t-2) + .1 y2(t-1) + u1(t-1) + .4 u2(t-2) + .3``,
    ``y2(t) = .7 y2(t-1) + .6 u1(t-2) - .5 u1(t-3) + .8 u2(t-1)``: the orders above."""
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((n, 2))
    y = np.zeros((n, 2))
    for t in range(3, n):
        y[t, 0] = (
            0.5 * y[t - 1, 0]
            - 0.2 * y[t - 2, 0]
            + 0.1 * y[t - 1, 1]
            + 1.0 * u[t - 1, 0]
            + 0.4 * u[t - 2, 1]
            + 0.3
        )
        y[t, 1] = (
            0.7 * y[t - 1, 1]
            + 0.6 * u[t - 2, 0]
            - 0.5 * u[t - 3, 0]
            + 0.8 * u[t - 1, 1]
        )
    return Trajectory(t=np.arange(n) * 0.1, u=u, y=y)


def known_arx_truth() -> dict[str, np.ndarray]:
    """``A_i`` (lag i+1), ``B_j`` (multiplying ``u(t-1-j)``: the envelope's nk is 1), c."""
    a = np.zeros((2, 2, 2))
    a[0] = [[0.5, 0.1], [0.0, 0.7]]
    a[1] = [[-0.2, 0.0], [0.0, 0.0]]
    b = np.zeros((3, 2, 2))
    b[0] = [[1.0, 0.0], [0.0, 0.8]]
    b[1] = [[0.0, 0.4], [0.6, 0.0]]
    b[2] = [[0.0, 0.0], [-0.5, 0.0]]
    return {"A": a, "B": b, "c": np.array([0.3, 0.0])}


def test_arx_matrix_orders_recover_a_known_2x2_arx_exactly():
    data = known_arx()
    m = ARX(na=NA, nb=NB, nk=NK).fit(data)
    pc, truth = m.physical_coefficients(), known_arx_truth()
    for k in ("A", "B", "c"):
        np.testing.assert_allclose(pc[k], truth[k], rtol=0, atol=1e-10, err_msg=k)
    # every coefficient outside a pair's orders is exactly zero, not just small
    assert np.count_nonzero(m.coef_) == m.complexity() == 6 + 5
    assert (m.na_, m.nb_, m.nk_) == (NA, NB, NK)
    assert m.n_warmup_ == 3  # u1(t-3) in y2's equation
    sim = m.simulate(data)  # free run, both outputs fed back
    assert sim.y.shape == (data.n_samples, 2) and sim.meta["status"] == "ok"
    assert np.max(np.abs(sim.y - data.y)) < 1e-9
    s = m.summary()
    assert s["na"] == NA and s["envelope"] == {"na": 2, "nb": 3, "nk": 1}


def test_arx_scalar_orders_on_mimo_are_the_same_for_every_pair():
    """A scalar is the same order for every pair: one joint least-squares problem,
    the same model as the matrix of that order (MISO per output)."""
    data = known_arx()
    joint = ARX(na=2, nb=3, nk=1).fit(data)
    rows = ARX(na=[[2, 2], [2, 2]], nb=[[3, 3], [3, 3]], nk=[[1, 1], [1, 1]]).fit(data)
    assert joint.rows_ is None and rows.rows_ is not None
    np.testing.assert_allclose(rows.coef_, joint.coef_, rtol=0, atol=1e-12)
    assert rows.complexity() == joint.complexity() == joint.coef_.size


def test_arx_matrix_orders_from_the_hydra_config():
    cfg = compose(
        ["method=arx", f"method.na={NA}", f"method.nb={NB}", f"method.nk={NK}"]
    )
    m = instantiate(cfg.method)(plant=None)
    assert m.na == NA and isinstance(m.na, list) and isinstance(m.na[0], list)
    m.fit(known_arx())
    np.testing.assert_allclose(
        m.physical_coefficients()["A"], known_arx_truth()["A"], atol=1e-10
    )


@pytest.mark.parametrize(
    ("field", "value", "shape"),
    [
        ("na", [[2, 1]], "2 x 2"),
        ("nb", [[1, 1, 1], [1, 1, 1]], "2 x 2"),
        ("nk", [1, 2, 3], "2 x 2"),
        ("na", [[2, 1], [1]], "n_y x n_y matrix"),  # ragged: before any data
    ],
)
def test_arx_bad_order_shape_is_a_one_line_error_naming_the_field(field, value, shape):
    kw = {"na": NA, "nb": NB, "nk": NK} | {field: value}
    with pytest.raises(IdentificationError) as exc:
        ARX(**kw).fit(known_arx(50))
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith(f"arx: {field} must be")
    assert shape in msg


def test_arx_bad_order_entries_and_config_shape_fail_before_any_work():
    with pytest.raises(IdentificationError, match=r"arx: na must be .*matrix"):
        ARX(na=[[2, -1], [0, 1]], nb=1).check_params()
    # orders for 2 outputs on the (SISO) default plant fail the config check, named
    cfg = compose(["method=arx", "method.na=[[2,1],[0,1]]", "method.nb=1"])
    with pytest.raises(ConfigError, match=r"arx: na must be a scalar or 1 x 1") as exc:
        build(cfg)
    assert "\n" not in str(exc.value)


# ------------------------------------------------------------------ ToyMIMO records


def toy_record(
    seeds: tuple[int, ...], *, multilevel: bool = False, horizon: float | None = None
) -> Trajectory:
    """ToyMIMO under one PRBS column per input, each from its own seed.

    ``multilevel`` sums two PRBS per column (levels 0/0.6 and 0/0.4, the second on
    half the clock): a binary input makes ``u^2`` a combination of ``1`` and ``u`` (the SINDYc
    docstring's caveat), so an exact recovery with a full polynomial library needs more
    than two levels.
    """
    plant = ToyMIMO()
    t = time_grid(plant, horizon)
    cols = []
    for j, seed in enumerate(seeds):
        rng = np.random.default_rng(seed)
        # input 0's column of a PRBS draws from ``rng`` itself (the SISO signal)
        if multilevel:  # levels 0, 0.4, 0.6, 1: inside prbs_range
            col = PRBS(low=0.0, high=0.6).sample(t, plant=plant, rng=rng)[:, :1]
            col = (
                col
                + PRBS(low=0.0, high=0.4, clock_period=1.0).sample(
                    t, plant=plant, rng=rng
                )[:, :1]
            )
        else:
            col = PRBS().sample(t, plant=plant, rng=rng)[:, :1]
        cols.append(col)
        assert len(np.unique(col)) == (4 if multilevel else 2), j
    return simulate(plant, t, np.hstack(cols), rtol=1e-10)


def toy_truth(plant: ToyMIMO) -> list[dict[str, float]]:
    """ToyMIMO's rhs term by term, in the libraries' feature names."""
    return [
        {"x1": -plant.a1, "x1 x2": plant.b, "u1": plant.c1},
        {"x2": -plant.a2, "x2^2": -plant.e, "u2": plant.c2, "u1": plant.d},
    ]


def assert_recovers(model, truth, rtol):
    """Exactly the true terms are active, each coefficient within ``rtol``."""
    names = model.feature_names_
    for i, eq in enumerate(truth):
        active = {names[j] for j in np.flatnonzero(model.coef_[i])}
        assert active == set(eq), (i, active)
        for term, value in eq.items():
            assert model.coef_[i, names.index(term)] == pytest.approx(value, rel=rtol)


def test_sindyc_recovers_toy_mimo_exactly_on_clean_data():
    data = toy_record((1, 2), multilevel=True)
    plant = ToyMIMO()
    m = SINDYc(plant=plant, degree=2, threshold=0.05).fit(data)
    assert m.coef_.shape == (2, 15)  # every monomial of degree <= 2 in x1 x2 u1 u2
    assert_recovers(m, toy_truth(plant), rtol=1e-4)


def test_ksindyc_fits_toy_mimo_and_free_runs_a_test_record():
    plant = ToyMIMO()
    m = KSINDYc(plant=plant).fit(toy_record((1, 2)))
    assert_recovers(m, toy_truth(plant), rtol=1e-4)
    test = toy_record((3, 4))
    sim = m.simulate(test)
    assert sim.meta["status"] == "ok" and sim.y.shape == test.y.shape
    for j in range(2):
        ev = evaluate(test.y[:, [j]], sim.y[:, [j]], n_warmup=m.n_warmup_)
        assert ev["nrmse"] < 1e-4, (j, ev)


def test_nl2sq_recovers_toy_mimo_parameters_from_a_perturbed_start():
    plant = ToyMIMO()
    m = NL2SQ(plant=plant, random_state=0).fit(toy_record((1, 2), horizon=30.0))
    rows = m.summary()["parameters"]
    assert set(rows) == set(plant.greybox_params)
    for name, row in rows.items():
        # the start is 30 % off every parameter (perturbation_kind="sign")
        assert abs(row["initial"] / row["true"] - 1.0) == pytest.approx(0.3), name
        assert m.params_[name] == pytest.approx(plant.params[name], rel=1e-5), name


# ------------------------------------------------------------------ N3ARX, 2 outputs

#: lags per channel: y1 two lags, y2 one; u1 one lag at delay 1, u2 two lags from delay 2
N3_LAGS = {"na": [2, 1], "nb": [1, 2], "nk": [1, 2]}


@pytest.fixture(scope="module")
def n3_fit():
    train, test = toy_record((1, 2), horizon=120.0), toy_record((3, 4), horizon=120.0)
    m = N3ARX(width=8, epochs=60, random_state=0, **N3_LAGS).fit(train)
    return m, train, test


def test_n3arx_two_outputs_train_and_free_run_beats_the_mean(n3_fit):
    m, train, test = n3_fit
    sim = m.simulate(test)
    assert sim.meta["status"] == "ok" and sim.y.shape == (test.n_samples, 2)
    for j in range(2):
        mean = np.full((test.n_samples, 1), train.y[:, j].mean())
        ev = evaluate(test.y[:, [j]], sim.y[:, [j]], n_warmup=m.n_warmup_)
        trivial = evaluate(test.y[:, [j]], mean, n_warmup=m.n_warmup_)
        assert ev["nrmse"] < 0.25 * trivial["nrmse"], (j, ev, trivial)


def test_n3arx_lags_per_channel_are_honoured(n3_fit):
    m, _, test = n3_fit
    assert (m.na_, m.nb_, m.nk_) == (N3_LAGS["na"], N3_LAGS["nb"], N3_LAGS["nk"])
    assert m.n_warmup_ == 3  # u2(t-3)
    # regressor: y1(t-1), y2(t-1), y1(t-2), u1(t-1), u2(t-2), u2(t-3)
    assert m.weights_["W1"].shape == (8, 6) and m.weights_["L"].shape == (2, 6)
    assert m.lags_.keep == (0, 1, 2, 4, 7, 9)
    assert m.grid_[0]["na"] == [2, 1] and "columns" in m.summary()["regressor"]
    # the free run's first step from measured lags is the one-step prediction there
    k = m.n_warmup_
    np.testing.assert_allclose(
        m.simulate(test).y[k], m.predict_one_step(test)[k], rtol=1e-12
    )


def test_n3arx_equal_lags_per_channel_are_the_scalar_model():
    data = two_channel_record()
    kw = {"width": 4, "epochs": 10, "random_state": 0}
    a = N3ARX(na=2, nb=2, **kw).fit(data)
    b = N3ARX(na=[2, 2], nb=[2, 2], nk=[1, 1], **kw).fit(data)
    assert b.lags_.keep is None and (b.na_, b.nb_, b.nk_) == (2, 2, 1)
    for name in PARAM_NAMES:
        np.testing.assert_array_equal(a.weights_[name], b.weights_[name])


@pytest.mark.parametrize("solver", ["adam", "lm"])
def test_n3arx_lags_per_channel_finetune(solver):
    data = two_channel_record()
    m = N3ARX(
        width=4,
        epochs=10,
        finetune_steps=3,
        finetune_horizon=20,
        finetune_solver=solver,
        random_state=0,
        **N3_LAGS,
    ).fit(data)
    assert m.history_["finetune"]["steps"] >= 1
    assert m.simulate(data).meta["status"] == "ok"


def test_n3arx_free_run_jacobian_with_lags_per_channel():
    """The sensitivity of a free run with a column selection matches differences."""
    traj = two_channel_record()
    m = N3ARX(width=5, solver="lm", max_iter=3, random_state=0, **N3_LAGS).fit(traj)
    w, lags = m._full_weights(), m.lags_
    ys, us = m.scaler_.y(traj.y), m.scaler_.u(traj.u)
    y_run, k_fail = m._run(w, lags, ys, us)
    assert k_fail is None
    phi_u = np.nan_to_num(input_regressors(us, lags.nb, lags.nk))
    sens = free_run_sensitivity(
        w, PARAM_NAMES, y_run, phi_u, lags.na, lags.max_lag, True, lags
    )
    rng = np.random.default_rng(0)
    h = 1e-6
    for name in PARAM_NAMES:  # a random direction in each weight block
        v = {k: np.zeros_like(w[k]) for k in PARAM_NAMES}
        v[name] = rng.standard_normal(w[name].shape)
        plus = m._run({k: w[k] + h * v.get(k, 0) for k in w}, lags, ys, us)[0]
        minus = m._run({k: w[k] - h * v.get(k, 0) for k in w}, lags, ys, us)[0]
        directional = sens @ np.concatenate([v[k].ravel() for k in PARAM_NAMES])
        fd = (plus - minus) / (2 * h)
        assert np.max(np.abs(fd - directional)) < 1e-5 * np.max(np.abs(fd)), name


@pytest.mark.parametrize(
    ("kw", "field"),
    [({"na": [2, 1, 1]}, "na"), ({"nb": [1]}, "nb"), ({"nk": [[1, 2]]}, "nk")],
)
def test_n3arx_bad_lag_shape_is_a_one_line_error_naming_the_field(kw, field):
    lags = N3_LAGS | kw
    with pytest.raises((IdentificationError, ValueError)) as exc:
        N3ARX(width=4, epochs=1, **lags).fit(two_channel_record(60))
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith(f"n3arx: {field} must be"), msg
