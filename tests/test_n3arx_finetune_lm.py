"""N3ARX's Levenberg-Marquardt fine-tuning on the free-run error (``finetune_solver="lm"``)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from nlsysid.config import compose
from nlsysid.data import Trajectory
from nlsysid.experiment import run_one
from nlsysid.identify.base import IdentificationError
from nlsysid.identify.n3arx import N3ARX, PARAM_NAMES, free_run_sensitivity
from nlsysid.identify.narx_data import Lags, input_regressors


def output_error_record(
    n: int, seed: int, noise: float
) -> tuple[Trajectory, np.ndarray]:
    """A first-order plant with a kinked input gain, measured with white output noise."""
    rng = np.random.default_rng(seed)
    u = np.repeat(rng.uniform(-1.0, 1.0, size=(n // 10, 1)), 10, axis=0)
    y = np.zeros((n, 1))
    for k in range(1, n):
        y[k, 0] = 0.9 * y[k - 1, 0] + 0.2 * u[k - 1, 0] + 0.1 * max(u[k - 1, 0], 0.0)
    measured = y + noise * rng.normal(size=y.shape)
    return Trajectory(t=np.arange(n, dtype=float), u=u, y=measured), y


def two_channel_record(n: int = 300) -> Trajectory:
    rng = np.random.default_rng(3)
    u = np.repeat(rng.uniform(-1.0, 1.0, size=(n // 10, 2)), 10, axis=0)
    y = np.zeros((n, 2))
    for k in range(1, n):
        y[k, 0] = 0.8 * y[k - 1, 0] + 0.5 * max(u[k - 1, 0] - 0.2, 0.0)
        y[k, 1] = 0.7 * y[k - 1, 1] + 0.3 * abs(u[k - 1, 1]) + 0.1 * y[k - 1, 0]
    return Trajectory(t=np.arange(n) * 0.1, u=u, y=y)


@pytest.mark.parametrize(
    ("na", "increment", "linear_term"), [(2, True, True), (3, False, False)]
)
def test_free_run_jacobian_matches_finite_differences(na, increment, linear_term):
    traj = two_channel_record()
    m = N3ARX(
        na=na,
        nb=na,
        width=6,
        solver="lm",
        max_iter=5,
        increment=increment,
        linear_term=linear_term,
        random_state=0,
    ).fit(traj)
    w = m._full_weights()
    lags = Lags(na, na, 1)
    ys, us = m.scaler_.y(traj.y), m.scaler_.u(traj.u)
    y_run, k_fail = m._run(w, lags, ys, us)
    assert k_fail is None
    names = PARAM_NAMES if linear_term else PARAM_NAMES[:4]
    phi_u = np.nan_to_num(input_regressors(us, lags.nb, lags.nk))
    sens = free_run_sensitivity(w, names, y_run, phi_u, na, lags.max_lag, increment)
    sizes = [w[k].size for k in names]
    cuts = np.cumsum([0, *sizes])
    p = np.concatenate([w[k].ravel() for k in names])
    rng = np.random.default_rng(0)
    # a few entries of every block, central differences
    picks = [
        int(rng.integers(a, b)) for a, b in itertools.pairwise(cuts) for _ in (0, 1)
    ]
    h = 1e-6
    for j in picks:
        runs = []
        for sign in (1.0, -1.0):
            q = p.copy()
            q[j] += sign * h
            wq = dict(w)
            for k, a, b in zip(names, cuts[:-1], cuts[1:], strict=True):
                wq[k] = q[a:b].reshape(w[k].shape)
            runs.append(m._run(wq, lags, ys, us)[0])
        fd = (runs[0] - runs[1]) / (2 * h)
        scale = max(float(np.max(np.abs(fd))), 1e-8)
        assert np.max(np.abs(fd - sens[:, :, j])) < 1e-5 * scale, (j, names)


def test_output_error_training_removes_the_noise_bias():
    """With white output noise the one-step (equation-error) fit is biased; LM on the
    free-run error is not, and simulates the noise-free plant far better."""
    train, _ = output_error_record(600, 0, 0.05)
    test, y_true = output_error_record(600, 1, 0.0)
    kw = {"solver": "lm", "na": 1, "nb": 1, "width": 4, "random_state": 0}
    errs = {}
    for steps in (0, 30):
        m = N3ARX(finetune_steps=steps, finetune_solver="lm", **kw).fit(train)
        y = m.simulate(test).y
        errs[steps] = float(np.sqrt(np.mean((y[1:] - y_true[1:]) ** 2)))
    assert errs[30] < 0.5 * errs[0], errs
    ft = m.history_["finetune"]
    assert ft["solver"] == "lm" and ft["improved"]
    assert 1 <= ft["best_step"] <= ft["steps"] <= 30
    # validation never gets worse than the one-step-trained start (the start is kept
    # unless a step beats it)
    assert (
        ft["best_score"] <= m.history_["val_rmse_one_step_trained"] / m.scaler_.y_std[0]
    )


def test_lm_finetune_after_adam_is_replayed_by_the_refit():
    train, _ = output_error_record(400, 2, 0.05)
    m = N3ARX(
        na=1,
        nb=1,
        width=4,
        epochs=20,
        finetune_steps=10,
        finetune_solver="lm",
        random_state=0,
    ).fit(train)
    ft, refit = m.history_["finetune"], m.history_["refit"]
    assert ft["solver"] == "lm" and ft["best_step"] >= 1
    # the steps the refit's replay really ran (its own record), not the request
    assert refit is not None and refit["finetune_steps"] == ft["best_step"]


def test_bad_finetune_solver_names_the_field():
    train, _ = output_error_record(200, 0, 0.0)
    with pytest.raises(IdentificationError, match="finetune_solver"):
        N3ARX(na=1, nb=1, width=4, finetune_solver="bfgs").fit(train)


def test_a_job_with_lm_finetuning_runs_from_the_config():
    m = run_one(
        compose(
            [
                "quick=true",
                "tracking=none",
                "method=n3arx",
                "excitation=prbs",
                "method.solver=lm",
                "method.finetune_solver=lm",
                "method.finetune_steps=3",
            ]
        )
    )
    assert np.isfinite(m["test/rmse"]) and m["time/fit_s"] > 0
