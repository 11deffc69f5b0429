"""N3ARX with the Levenberg-Marquardt trainer (``solver="lm"``)."""

from __future__ import annotations

import numpy as np
import pytest

from nlsysid.data import Trajectory
from nlsysid.identify.arx import ARX
from nlsysid.identify.base import IdentificationError
from nlsysid.identify.n3arx import N3ARX
from nlsysid.identify.n3arx import lm as n3arx_lm


def record(n: int = 600, seed: int = 0) -> Trajectory:
    """Two inputs, two outputs; each output has a nonlinearity a ReLU layer can fit."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.1
    u = np.repeat(rng.uniform(-1.0, 1.0, size=(n // 10, 2)), 10, axis=0)
    y = np.zeros((n, 2))
    for k in range(1, n):
        y[k, 0] = 0.8 * y[k - 1, 0] + 0.5 * max(u[k - 1, 0] - 0.2, 0.0)
        y[k, 1] = 0.7 * y[k - 1, 1] + 0.3 * abs(u[k - 1, 1]) + 0.1 * y[k - 1, 0]
    return Trajectory(t=t, u=u, y=y)


def one_step_rmse(model, traj: Trajectory) -> np.ndarray:
    k = model.n_warmup_
    pred = model.predict_one_step(traj)
    return np.sqrt(np.mean((pred[k:] - traj.y[k:]) ** 2, axis=0))


def test_lm_fits_a_relu_system_that_arx_cannot():
    """Exact Jacobian: the one-step error of both outputs falls far below the linear
    start's (a wrong Jacobian block would leave that output at the ARX level)."""
    traj = record()
    kw = {"na": 1, "nb": 1, "width": 8, "weight_decay": 0.0}
    m = N3ARX(solver="lm", val_fraction=0.0, random_state=0, **kw).fit(traj)
    arx = ARX(na=1, nb=1).fit(traj)
    lm, lin = one_step_rmse(m, traj), one_step_rmse(arx, traj)
    assert np.all(lm < 0.05 * lin), (lm, lin)
    assert 1 <= m.history_["epochs"] <= m.max_iter


def test_lm_beats_adam_per_step_on_the_same_start():
    """Same objective and initial weights: 30 LM steps reach a lower one-step error than
    30 Adam epochs."""
    traj = record()
    kw = {"na": 1, "nb": 1, "width": 8, "val_fraction": 0.0, "random_state": 0}
    lm = N3ARX(solver="lm", max_iter=30, **kw).fit(traj)
    adam = N3ARX(solver="adam", epochs=30, **kw).fit(traj)
    assert np.all(one_step_rmse(lm, traj) < one_step_rmse(adam, traj))


def test_lm_early_stopping_and_no_refit_by_default():
    traj = record(800)
    m = N3ARX(solver="lm", na=1, nb=1, width=8, lm_patience=3, random_state=0)
    m.fit(traj)
    h = m.history_
    assert h["refit"] is None  # refit=None: no refit with LM
    assert 0 <= h["best_epoch"] <= h["epochs"] <= m.max_iter
    # stopped by patience, by convergence, or at max_iter: never more than patience past
    assert h["epochs"] - h["best_epoch"] <= 3 or h["epochs"] == m.max_iter
    adam = N3ARX(na=1, nb=1, width=8, epochs=8, random_state=0).fit(traj)
    assert adam.history_["refit"] is not None  # refit=None: Adam refits
    forced = N3ARX(solver="lm", refit=True, na=1, nb=1, width=8, random_state=0)
    assert forced.fit(traj).history_["refit"]["epochs"] == forced.history_["best_epoch"]


def test_lm_same_seed_same_weights():
    traj = record()
    kw = {"solver": "lm", "na": 1, "nb": 1, "width": 8, "max_iter": 10}
    a = N3ARX(random_state=5, **kw).fit(traj)
    b = N3ARX(random_state=5, **kw).fit(traj)
    c = N3ARX(random_state=6, **kw).fit(traj)
    for k in a.weights_:
        np.testing.assert_array_equal(a.weights_[k], b.weights_[k])
    assert not np.array_equal(a.weights_["W1"], c.weights_["W1"])


def test_lm_without_linear_term_and_level_form():
    traj = record()
    m = N3ARX(
        solver="lm",
        na=1,
        nb=1,
        width=16,
        linear_term=False,
        increment=False,
        val_fraction=0.0,
        random_state=0,
    ).fit(traj)
    assert np.all(m.weights_["L"] == 0)  # not a parameter without the linear term
    sim = m.simulate(traj)
    assert sim.meta["status"] == "ok" and np.all(np.isfinite(sim.y))


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"solver": "sgd"}, "solver"),
        ({"solver": "lm", "max_iter": 0}, "max_iter"),
        ({"solver": "lm", "lm_patience": 0}, "lm_patience"),
        ({"refit": "yes"}, "refit"),
        ({"solver": "lm", "early_stopping": "best"}, "early_stopping"),
    ],
)
def test_lm_bad_hyperparameters_name_the_field(kw, field):
    with pytest.raises(IdentificationError, match=field):
        N3ARX(na=1, nb=1, width=4, **kw).fit(record(200))


def test_a_job_with_the_lm_solver_runs_from_the_config():
    """``method.solver=lm`` on the Hydra command line reaches the estimator."""
    from nlsysid.config import build, compose
    from nlsysid.experiment import run_one

    cfg = compose(["quick=true", "tracking=none", "method=n3arx", "method.solver=lm"])
    assert build(cfg).method.solver == "lm"
    m = run_one(cfg)
    assert np.isfinite(m["test/rmse"]) and m["time/fit_s"] > 0


def linear_record(n: int = 400, seed: int = 0) -> Trajectory:
    """An exactly linear first-order system: the ARX of lags (1, 1) reproduces it."""
    rng = np.random.default_rng(seed)
    u = np.repeat(rng.uniform(-1.0, 1.0, size=(n // 10, 1)), 10, axis=0)
    y = np.zeros((n, 1))
    for k in range(1, n):
        y[k] = 0.9 * y[k - 1] + 0.2 * u[k - 1]
    return Trajectory(t=np.arange(n) * 0.1, u=u, y=y)


def test_start_loss_is_the_linear_starts_one_step_mse():
    """``history_["start_loss"]``: the same for both solvers (same start), at most the
    target's variance (least squares with an intercept), zero on an exactly linear
    system and clearly above zero on one with a nonlinearity ARX cannot fit."""
    kw = {"na": 1, "nb": 1, "width": 8, "random_state": 0, "max_iter": 2, "epochs": 2}
    nonlin = record()
    lm = N3ARX(solver="lm", **kw).fit(nonlin).history_["start_loss"]
    adam = N3ARX(solver="adam", **kw).fit(nonlin).history_["start_loss"]
    assert lm == pytest.approx(adam, rel=1e-12)
    assert 1e-3 < lm <= 1.0
    exact = N3ARX(solver="lm", **kw).fit(linear_record()).history_["start_loss"]
    assert exact < 1e-20


@pytest.mark.parametrize("n_outputs", [1, 2])
def test_lm_normal_equations_summed_in_blocks_give_the_same_fit(monkeypatch, n_outputs):
    """J'J and J'r summed over row blocks (one block or many) give the same LM steps."""
    traj = record(400)
    traj = Trajectory(t=traj.t, u=traj.u, y=traj.y[:, :n_outputs])
    kw = {"solver": "lm", "na": 2, "nb": 2, "width": 6, "max_iter": 8}
    whole = N3ARX(random_state=0, **kw).fit(traj)
    monkeypatch.setattr(n3arx_lm, "GRAM_ROWS", 37)  # 11 blocks, the last one short
    blocks = N3ARX(random_state=0, **kw).fit(traj)
    assert blocks.history_["epochs"] == whole.history_["epochs"]
    for k in ("W1", "b1", "W2", "b2", "L"):
        np.testing.assert_allclose(
            blocks.weights_[k], whole.weights_[k], rtol=1e-7, atol=1e-10
        )
