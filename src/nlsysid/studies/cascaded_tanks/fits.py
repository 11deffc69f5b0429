"""How each method meets the measured records of the Cascaded Tanks benchmark.

* **NL2SQ** on the grey-box plant with ``estimate_x0=True``, started from the pre-fit
  (:mod:`~nlsysid.studies.cascaded_tanks.prefit`). Its residual is ``C x`` (linear output
  map), so the samples where the sensor clips are left out of its training mask; its
  free run applies the plant's clip.
* **kSINDYc / SINDYc** regress on states, and the upper tank is not measured: ``x1`` comes
  from the free run of the NL2SQ-fitted grey-box model (an open-loop observer), ``x2`` is
  the measured level. The input changes at every sample and the methods differentiate
  per input segment, so the record is refined to ``n_sub`` points per sample
  (:func:`refine_record`). Their key terms are evaluated with the fitted plant's offsets
  and overflow levels.
* **ARX / N3ARX** on ``(u, y)`` directly; the test record's free run starts from the
  estimation record's first lagged outputs (both records start from the same state).
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import PchipInterpolator

from nlsysid import methods
from nlsysid.data import Trajectory
from nlsysid.plants.cascaded_tanks import CascadedTanks
from nlsysid.simulate import simulate
from nlsysid.studies.cascaded_tanks.initial_state import fit_window_state, rk4_outputs
from nlsysid.studies.cascaded_tanks.prefit import PrefitResult, prefit_greybox
from nlsysid.studies.cascaded_tanks.protocol import N_INIT, clipped
from nlsysid.studies.cascaded_tanks.settings import StudySettings


def fit_quietly(model: Any, *data: Any) -> Any:
    """``model.fit(*data)`` with its warnings silenced (the study's table reports each
    fit's outcome)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return model.fit(*data)


def fit_greybox(
    train: Trajectory,
    settings: StudySettings,
    *,
    plant: CascadedTanks | None = None,
    rng: Any = None,
) -> tuple[Any, PrefitResult]:
    """Pre-fit (multi-start RK4) then NL2SQ with an estimated initial state.

    The pre-fit's output clips as the sensor does, so it fits every sample; NL2SQ's
    residual is ``C x`` (no clip), so the clipped samples are left out of it. Both
    estimate ``settings.greybox_params``; NL2SQ stops on its evaluation count alone (no
    wall-clock budget, so the fit does not depend on the machine's load). Returns the fitted
    :class:`~nlsysid.identify.nl2sq.NL2SQ` (its ``plant_`` and ``x0_``) and the pre-fit.
    """
    mask = ~clipped(train.y)
    pre = prefit_greybox(
        train,
        plant=plant,
        mask=np.ones(train.n_samples, dtype=bool),
        params=settings.greybox_params,
        n_starts=settings.prefit_starts,
        max_nfev=settings.prefit_nfev,
        random_state=rng,
    )
    model = methods.get(
        "nl2sq",
        plant=pre.plant,  # start values: the pre-fit's; x0 start: the pre-fit's
        params=settings.greybox_params,
        estimate_x0=True,
        max_seconds=None,
        perturbation=0.0,
        max_nfev=settings.nl2sq_nfev,
        rtol=1e-6,
    )
    fit_quietly(model, train, mask)
    return model, pre


def fine_grid(record: Trajectory, n_sub: int) -> tuple[NDArray, NDArray]:
    """The record's time grid ``n_sub`` times finer and its input held on it."""
    n, dt = record.n_samples, record.dt
    t = np.arange((n - 1) * n_sub + 1) * (dt / n_sub) + record.t[0]
    return t, np.repeat(record.u, n_sub, axis=0)[: t.size]


def level_states(
    record: Trajectory, t: NDArray, u: NDArray, x: NDArray, suffix: str
) -> Trajectory:
    """Both tank levels ``x`` (time-first) on the refined grid ``t``, the lower one as the
    output, named after ``record`` with ``suffix``: the record a state regression fits."""
    return Trajectory(
        t=t,
        u=u,
        y=x[:, [1]],
        x=x,
        name=f"{record.name}_{suffix}",
        meta=dict(record.meta),
    )


def unclipped_mask(record: Trajectory, n_sub: int) -> NDArray:
    """Refined samples (:func:`fine_grid`) not within one interval of a clipped
    measurement."""
    size = (record.n_samples - 1) * n_sub + 1
    bad = np.zeros(size, dtype=bool)
    for k in np.flatnonzero(clipped(record.y)):
        bad[max(0, (k - 1) * n_sub) : min(size, (k + 1) * n_sub + 1)] = True
    return ~bad


def refine_record(
    plant: CascadedTanks,
    x0: NDArray,
    record: Trajectory,
    n_sub: int,
    *,
    measured_level: bool = True,
) -> tuple[Trajectory, NDArray]:
    """The record on a grid ``n_sub`` times finer, with the grey-box state estimate.

    Returns the refined trajectory (``u`` held, ``x1`` from the grey-box free run from
    ``x0``, ``x2`` the PCHIP interpolant of the measured level, or the grey-box level
    when ``measured_level`` is False) and the mask of refined samples that are not within
    one interval of a clipped measurement.
    """
    t, u = fine_grid(record, n_sub)
    xg = simulate(plant, t, u, x0, check_input=False).x
    x2 = PchipInterpolator(record.t, record.y[:, 0])(t) if measured_level else xg[:, 1]
    traj = level_states(record, t, u, np.column_stack([xg[:, 0], x2]), "refined")
    mask = unclipped_mask(record, n_sub) if measured_level else np.ones(t.size, bool)
    return traj, mask


def fit_state_method(
    name: str,
    greybox: CascadedTanks,
    x0: NDArray,
    train: Trajectory,
    test: Trajectory,
    settings: StudySettings,
    *,
    n_init: int = N_INIT,
) -> tuple[Any, NDArray, NDArray, dict[str, Any]]:
    """kSINDYc or SINDYc on the estimated state; its free runs on the test record.

    The free run starts from the grey-box estimate ``x0`` and is computed on the refined
    test grid (every ``n_sub``-th sample is kept: the same zero-order-hold run; the
    refined grid gives the SINDy free run its per-sample evaluation budget). The output
    is the state ``x2`` through the sensor's clip ``min(x2, y_max)``. The second free
    run starts from the state fitted to the first ``n_init`` test samples
    (:func:`~nlsysid.studies.cascaded_tanks.initial_state.fit_window_state`). Returns
    the model, both runs and the row's details.
    """
    fine_train, mask = refine_record(greybox, x0, train, settings.n_sub)
    kw = dict(getattr(settings, name, {}) or {})
    model = methods.get(name, plant=greybox, **kw)
    fit_quietly(model, fine_train, mask)
    info = {"equations": model.equations(4)}
    return model, *state_model_runs(model, test, x0, settings.n_sub, n_init, info)


def state_model_runs(
    model: Any,
    test: Trajectory,
    x0: NDArray,
    n_sub: int,
    n_init: int,
    info: dict[str, Any],
) -> tuple[NDArray, NDArray, dict[str, Any]]:
    """A state-space SINDy model's two test free runs: from ``x0`` (no test output) and
    from the state fitted to the first ``n_init`` test outputs, each on the grid refined
    ``n_sub`` times (the input held; only the initial state is read). Sets
    ``info["status"]`` and ``info["x0_window"]``."""

    def run(record: Trajectory, start: NDArray) -> tuple[NDArray, Any]:
        t, u = fine_grid(record, n_sub)
        x = np.tile(np.asarray(start, dtype=float), (t.size, 1))
        fine = Trajectory(t=t, u=u, y=x[:, [1]], x=x, name=record.name)
        sim = model.simulate(fine)
        y = np.asarray(sim.y, dtype=float)[::n_sub, 0]
        return np.minimum(y, CascadedTanks().y_max), sim

    y, sim = run(test, x0)
    info["status"] = sim.meta.get("status", "ok")
    if info["status"] != "ok":
        info["message"] = sim.meta.get("message", "")
    window = test[:n_init]  # the only test outputs the state may see
    x0_b = fit_window_state(
        lambda z: run(window, z)[0], window.y[:, 0], x0, max_nfev=20
    )
    info["x0_window"] = x0_b.tolist()
    return y, run(test, x0_b)[0], info


def fit_narx(
    name: str,
    train: Trajectory,
    test: Trajectory,
    *,
    n_init: int = N_INIT,
    **hyper: Any,
) -> tuple[Any, NDArray, NDArray, dict[str, Any]]:
    """ARX or N3ARX on ``(u, y)``; two free runs on the test record: from the
    estimation record's first ``n_warmup_`` outputs (the shared initial state; no test
    output is used) and from the test record's own first ``n_warmup_ <= n_init``
    outputs (the ``nonlinear-benchmarks`` window)."""
    model = methods.get(name, **hyper)
    fit_quietly(model, train)
    nw = int(model.n_warmup_)
    if nw > n_init:
        raise ValueError(f"{name}: needs {nw} warm-up samples, the window has {n_init}")
    start = test.with_(y=np.vstack([train.y[:nw], test.y[nw:]]))
    sim = model.simulate(start)
    # the window's outputs and the input: the free run reads y[:nw] only
    own = test.with_(y=np.vstack([test.y[:nw], np.zeros_like(test.y[nw:])]))
    sim_b = model.simulate(own)
    info = {"status": sim.meta.get("status", "ok"), "n_warmup": nw}
    summ = model.summary()
    for k in ("na", "nb", "width", "equation"):
        if k in summ:
            info[k] = summ[k]
    y = np.asarray(sim.y, dtype=float)[:, 0]
    return model, y, np.asarray(sim_b.y, dtype=float)[:, 0], info


def greybox_window_run(model: Any, test: Trajectory, n_init: int = N_INIT) -> NDArray:
    """The NL2SQ grey box's test free run from the state fitted to the first ``n_init``
    test outputs (the ``nonlinear-benchmarks`` score)."""
    plant = model.plant_
    window = test[:n_init]  # the only test outputs the state may see
    outputs = rk4_outputs(plant, window.u, window.dt)
    x0_b = fit_window_state(outputs, window.y[:, 0], model.x0_)
    sim = model.simulate(test.with_(x=np.tile(x0_b, (test.n_samples, 1))))
    return np.asarray(sim.y, dtype=float)[:, 0]
