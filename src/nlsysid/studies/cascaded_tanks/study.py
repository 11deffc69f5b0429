"""The Cascaded Tanks study: every method on measured data, under the benchmark's protocol.

Protocol (Schoukens, Mattsson, Wigren, Noël 2016; ``shared/data/README.md``)
----------------------------------------------------------------------------
* Train on the estimation record (1024 samples, Ts = 4 s) only; nothing of the test
  record's output is used by any fit or choice.
* Simulate the test record **freely** under its input. Both records start from the same
  unknown state, so for the benchmark's figure the initial condition is estimated on the
  estimation record and used for both: the grey-box model's estimated ``x(0)``; for the
  NARX models (ARX, N3ARX) the first lagged outputs of the estimation record stand in for
  the test record's. Score the RMSE [V] over all 1024 test samples.
* The ``nonlinear-benchmarks`` convention: the state is initialised from the first
  ``n_init = 50`` test samples only (a state-space model's initial state fitted to them
  by least squares, :mod:`~nlsysid.studies.cascaded_tanks.initial_state`; a NARX model's
  lagged outputs taken from them), a second free run is scored from sample 50 on.
* Beside the published numbers and the train-mean predictor.

Every method comes from the registry (:func:`nlsysid.methods.get`) and is fitted and
simulated by :mod:`~nlsysid.studies.cascaded_tanks.fits`; each goes through one guarded
call (:func:`attempt`), so a method that raises is a failed row of the table and the
others are kept. Δ0 (CANM) is computed on the fitted grey-box plant
(:mod:`~nlsysid.studies.cascaded_tanks.delta0`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from nlsysid import io
from nlsysid.data import Trajectory
from nlsysid.experiment import fit_random_state
from nlsysid.io import BenchmarkData
from nlsysid.plants.cascaded_tanks import CascadedTanks
from nlsysid.studies.cascaded_tanks.delta0 import greybox_delta0
from nlsysid.studies.cascaded_tanks.fits import (
    fit_greybox,
    fit_narx,
    fit_state_method,
    greybox_window_run,
    state_model_runs,
)
from nlsysid.studies.cascaded_tanks.hybrid import fit_hybrid
from nlsysid.studies.cascaded_tanks.initial_state import fit_window_state, rk4_outputs
from nlsysid.studies.cascaded_tanks.output_only import fit_output_only
from nlsysid.studies.cascaded_tanks.prefit import PrefitResult
from nlsysid.studies.cascaded_tanks.protocol import (
    PNLSS_RMSE,
    PUBLISHED,
    rmse_scores,
)
from nlsysid.studies.cascaded_tanks.settings import StudySettings

#: errors a method's fit may raise on these data: recorded as a failed row of the study
#: (programming errors, NotImplementedError and RecursionError among them, still raise)
GUARDED = (ValueError, ArithmeticError, np.linalg.LinAlgError, RuntimeError)
#: table labels of the rows (ARX's names the lags it chose; N3ARX's its seeds)
LABELS = {
    "train_mean": "train-mean predictor",
    "nl2sq": "NL2SQ grey box (overflow, offsets, outlet exponents, estimated x0)",
    "nl2sq_sqrt": "NL2SQ grey box, square-root outlets (the previous structure)",
    "hybrid": "hybrid grey box: NL2SQ grey box + sparse learned correction",
    "ksindyc": "kSINDYc on the grey-box state estimate",
    "ksindyc_output": "kSINDYc from the measured output alone (latent upper level)",
    "sindyc": "SINDYc on the grey-box state estimate",
    "arx": "ARX (lags chosen on the estimation record)",
    "arx22": "ARX(2,2)",
}


@dataclass(frozen=True)
class Attempt:
    """Outcome of :func:`attempt`: the value, or the error the call raised."""

    value: Any
    error: Exception | None
    seconds: float


def attempt(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Attempt:
    """``fn(*args, **kwargs)``, with an error of :data:`GUARDED` as its outcome.

    ``NotImplementedError`` and ``RecursionError`` (``RuntimeError`` subclasses that
    signal a programming error) still raise.
    """
    t0 = time.perf_counter()
    try:
        value = fn(*args, **kwargs)
    except GUARDED as err:
        if isinstance(err, NotImplementedError | RecursionError):
            raise
        return Attempt(None, err, time.perf_counter() - t0)
    return Attempt(value, None, time.perf_counter() - t0)


@dataclass(frozen=True)
class Run:
    """A fitted method's free run of the test record and what its row reports.

    Attributes
    ----------
    y : ndarray (N,)
        Free-run test output [V] from the state estimated on the estimation record.
    y_b : ndarray (N,)
        Free-run test output [V] from the state estimated on the first ``n_init`` test
        samples (the ``nonlinear-benchmarks`` score reads it from ``n_init`` on).
    status : str
        The free run's status (``ok``, ``diverged``).
    details : any
        The row's ``details``.
    label : str, optional
        The row's label where it depends on the fit (ARX's chosen lags).
    keep : any
        What later steps need (the grey box: its NL2SQ model and pre-fit).
    """

    y: NDArray
    y_b: NDArray
    status: str
    details: Any
    label: str | None = None
    keep: Any = None


def make_row(
    method: str,
    label: str,
    y_true: NDArray,
    y: NDArray,
    *,
    n_init: int,
    y_b: NDArray | None = None,
    **extra: Any,
) -> dict[str, Any]:
    """A row of the table: the benchmark's RMSE of ``y`` over all samples, the
    ``nonlinear-benchmarks`` RMSE of ``y_b`` (default ``y``) from ``n_init`` on, and
    ``extra`` (status, details)."""
    a = rmse_scores(y_true, y, n_init)[0]
    b = rmse_scores(y_true, y if y_b is None else y_b, n_init)[1]
    row = {"method": method, "label": label, "rmse_1024": a, "rmse_nb": b}
    row.update(extra)
    row.setdefault("status", "ok" if math.isfinite(a) else "diverged")
    return row


def error_text(err: Exception) -> str:
    """``"TypeName: message"``."""
    return f"{type(err).__name__}: {err}"


class Table:
    """The study's rows and free-run predictions, filled one guarded call at a time."""

    def __init__(self, data: BenchmarkData, methods: tuple[str, ...], say: Any) -> None:
        self.y_true = data.test.y[:, 0]
        self.n_init = data.n_init
        self.methods = methods
        self.say = say
        self.rows: list[dict[str, Any]] = []
        self.predictions: dict[str, NDArray] = {}
        self.errors: dict[str, Exception] = {}

    def add(self, name: str, label: str, y: NDArray, **extra: Any) -> None:
        """The row of ``name`` from its free runs ``y`` and ``y_b`` (in ``extra``)."""
        self.rows.append(
            make_row(name, label, self.y_true, y, n_init=self.n_init, **extra)
        )
        self.predictions[name] = y

    def run(
        self, name: str, fn: Callable[..., Run], *args: Any, **kwargs: Any
    ) -> Run | None:
        """``fn(*args, **kwargs)`` through :func:`attempt`, and its row when ``name``
        is a requested method: a method that raised is a failed row (None is
        returned) and the rows already made are kept."""
        out = attempt(fn, *args, **kwargs)
        if out.error is not None:
            self.errors[name] = out.error
            self.say(f"{name} failed: {error_text(out.error)}")
            if name in self.methods:
                self.rows.append(
                    {
                        "method": name,
                        "label": LABELS[name],
                        "rmse_1024": math.inf,
                        "rmse_nb": math.inf,
                        "status": "failed",
                        "fit_seconds": float(out.seconds),
                        "details": {"error": error_text(out.error)},
                    }
                )
                self.predictions[name] = np.full(self.y_true.size, np.nan)
            return None
        run: Run = out.value
        if name in self.methods:
            self.add(
                name,
                run.label or LABELS[name],
                run.y,
                y_b=run.y_b,
                status=run.status,
                fit_seconds=out.seconds,
                details=run.details,
            )
        return run


# ---------------------------------------------------------------------- the methods


def _nl2sq(
    train: Trajectory,
    test: Trajectory,
    settings: StudySettings,
    rng: Any,
    n_init: int,
) -> Run:
    model, pre = fit_greybox(train, settings, rng=rng)
    sim = model.simulate(test)
    y_train = np.asarray(model.simulate(train).y, dtype=float)[:, 0]
    details = {
        "train_rmse": rmse_scores(train.y[:, 0], y_train)[0],
        "prefit_rmse_train": pre.rmse,
        "prefit_seconds": pre.seconds,
        "params": dict(model.params_),
    }
    y = np.asarray(sim.y, dtype=float)[:, 0]
    y_b = greybox_window_run(model, test, n_init)
    return Run(y, y_b, sim.meta.get("status", "ok"), details, keep=(model, pre))


def _fitted_greybox(greybox: Run | None, why: Exception | None) -> Any:
    """The fitted NL2SQ grey box a row builds on, or the grey box's failure."""
    if greybox is None:
        raise RuntimeError(f"the grey-box fit failed: {why}")
    return greybox.keep[0]


def _hybrid(
    greybox: Run | None,
    why: Exception | None,
    train: Trajectory,
    test: Trajectory,
    settings: StudySettings,
    n_init: int,
) -> Run:
    model = _fitted_greybox(greybox, why)  # it corrects the fitted grey box
    hyb = fit_hybrid(
        model.plant_,
        model.x0_,
        train,
        params=settings.greybox_params,
        max_nfev=settings.hybrid_nfev,
    )
    u, dt = test.u[:, 0], test.dt
    window = test[:n_init]  # the only test outputs the state may see
    outputs = rk4_outputs(hyb.plant, window.u, dt, correction=hyb.correction)
    x0_b = fit_window_state(outputs, window.y[:, 0], hyb.x0)
    y, y_b = hyb.outputs(u, dt, hyb.x0), hyb.outputs(u, dt, x0_b)
    details = {
        "terms": hyb.terms(),
        "train_rmse": hyb.train_rmse,
        "path": hyb.path,
        "params": dict(hyb.plant.params),
        "x0": hyb.x0.tolist(),
        "x0_window": x0_b.tolist(),
    }
    status = "ok" if np.all(np.isfinite(y)) else "diverged"
    return Run(y, y_b, status, details, keep=hyb)


def _state_method(
    name: str,
    greybox: Run | None,
    why: Exception | None,
    train: Trajectory,
    test: Trajectory,
    settings: StudySettings,
    n_init: int,
) -> Run:
    model = _fitted_greybox(greybox, why)  # it regresses on its state estimate
    _, y, y_b, info = fit_state_method(
        name, model.plant_, model.x0_, train, test, settings, n_init=n_init
    )
    return Run(y, y_b, info["status"], info)


def _ksindyc_output(
    train: Trajectory, test: Trajectory, settings: StudySettings, n_init: int
) -> Run:
    model, info = fit_output_only(train, settings.n_sub, settings.ksindyc_output)
    # the shared initial state, from the estimation record's first n_init samples
    est = train[:n_init]
    start = np.asarray(info["x0"], dtype=float)
    x0 = state_model_runs(model, est, start, settings.n_sub, n_init, {})[2]
    x0 = np.asarray(x0["x0_window"], dtype=float)
    y, y_b, info = state_model_runs(model, test, x0, settings.n_sub, n_init, info)
    info["x0"] = x0.tolist()
    return Run(y, y_b, info["status"], info)


def _arx(name: str, train: Trajectory, test: Trajectory, n_init: int) -> Run:
    hyper = {"na": 2, "nb": 2} if name == "arx22" else {}
    model, y, y_b, info = fit_narx("arx", train, test, n_init=n_init, **hyper)
    label = (
        f"ARX({model.na_},{model.nb_}), lags chosen on the estimation record"
        if name == "arx"
        else None
    )
    return Run(y, y_b, info["status"], info, label=label)


def _n3arx(
    table: Table, train: Trajectory, test: Trajectory, seq: Any, settings: StudySettings
) -> None:
    """N3ARX with ``settings.n3arx_seeds`` seeds, each through :func:`attempt`: the row
    is their mean (a failed seed scores inf), the prediction the first seed's."""
    ys, scores, infos, secs = [], [], [], []
    for child in seq.spawn(int(settings.n3arx_seeds)):
        out = attempt(
            fit_narx,
            "n3arx",
            train,
            test,
            n_init=table.n_init,
            random_state=fit_random_state(child),
            **settings.n3arx,
        )
        if out.error is None:
            _, y, y_b, info = out.value
        else:
            y = y_b = np.full(test.n_samples, np.nan)
            info = {"status": "failed", "error": error_text(out.error)}
            table.say(f"n3arx failed: {info['error']}")
        secs.append(out.seconds)
        ys.append(y)
        row = make_row("n3arx", "", table.y_true, y, n_init=table.n_init, y_b=y_b)
        scores.append((row["rmse_1024"], row["rmse_nb"]))
        infos.append(info)
    a = np.array([s[0] for s in scores])
    b = np.array([s[1] for s in scores])
    table.rows.append(
        {
            "method": "n3arx",
            "label": f"N3ARX (mean of {len(ys)} seed{'s' if len(ys) > 1 else ''})",
            "rmse_1024": float(np.mean(a)),
            "rmse_nb": float(np.mean(b)),
            "rmse_1024_seeds": [float(v) for v in a],
            "status": (
                "ok"
                if np.all(np.isfinite(a))
                else "failed"
                if all(i.get("status") == "failed" for i in infos)
                else "diverged"
            ),
            "fit_seconds": float(np.sum(secs)),
            "details": infos,
        }
    )
    table.predictions["n3arx"] = ys[0]


# ---------------------------------------------------------------------- the study


@dataclass
class StudyResult:
    """Everything :func:`run_study` measured.

    Attributes
    ----------
    rows : list of dict
        One per method (and the train-mean predictor): ``method``, ``label``,
        ``rmse_1024`` (the benchmark's), ``rmse_nb`` (``nonlinear-benchmarks``'), ``status``, ``fit_seconds`` (the method's guarded
        call: fit and test free run), ``details``.
    predictions : dict of str -> ndarray (1024,)
        Free-run test outputs [V] per method (the N3ARX entry is its first seed).
    data : BenchmarkData
        The records.
    greybox : NL2SQ or None
        The fitted grey-box model (``plant_``, ``x0_``).
    prefit : PrefitResult or None
    delta0 : dict or None
        :func:`greybox_delta0` of the fitted plant.
    settings : StudySettings
    hybrid : HybridResult or None
        The fitted hybrid grey box (its plant, correction, ``x0``).
    """

    rows: list[dict[str, Any]]
    predictions: dict[str, NDArray]
    data: BenchmarkData
    greybox: Any
    prefit: PrefitResult | None
    delta0: dict[str, Any] | None
    settings: StudySettings
    hybrid: Any = None

    def best(self) -> dict[str, Any]:
        """The row with the lowest 1024-sample RMSE (the train mean excluded)."""
        rows = [r for r in self.rows if r["method"] != "train_mean"]
        return min(rows, key=lambda r: r["rmse_1024"])

    def numbers(self) -> dict[str, Any]:
        """The JSON-serialisable summary for the report."""

        def num(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        out: dict[str, Any] = {
            "benchmark": "cascaded_tanks",
            "protocol": (
                "train on the estimation record; rmse_1024: free-run simulation of the "
                "test record from the initial state estimated on the estimation record, "
                "RMSE [V] over all 1024 test samples; rmse_nb (nonlinear-benchmarks, "
                "n_init = 50): a second free run from the state fitted to the first 50 "
                "test outputs only, RMSE over samples 50-1023"
            ),
            "settings": {
                k: (list(v) if isinstance(v, tuple) else v)
                for k, v in dataclasses.asdict(self.settings).items()
            },
            "results": [
                {
                    "method": r["method"],
                    "label": r["label"],
                    "rmse_1024": num(r["rmse_1024"]),
                    "rmse_nb": num(r["rmse_nb"]),
                    "status": r["status"],
                    **(
                        {"rmse_1024_seeds": [num(v) for v in r["rmse_1024_seeds"]]}
                        if "rmse_1024_seeds" in r
                        else {}
                    ),
                }
                for r in self.rows
            ],
            "published": [dict(p) for p in PUBLISHED],
            "best": {
                "method": self.best()["method"],
                "rmse_1024": num(self.best()["rmse_1024"]),
            },
            "beats_pnlss": bool(self.best()["rmse_1024"] < PNLSS_RMSE),
        }
        if self.greybox is not None:
            gb = self.greybox
            out["greybox"] = {
                "params": dict(gb.params_),
                "std_errors": {k: num(v) for k, v in gb.std_errors_.items()},
                "x0": list(map(float, gb.x0_)),
                "fixed": {
                    k: float(v)
                    for k, v in gb.plant_.params.items()
                    if k not in gb.params_
                },
            }
        if self.delta0 is not None:
            out["delta0"] = self.delta0
        keep = {
            "hybrid": ("terms", "train_rmse", "path", "params", "x0", "x0_window"),
            "ksindyc_output": ("tau", "x0", "x0_window", "equations"),
        }
        for r in self.rows:  # what the new rows fitted (plain numbers and text)
            d = r.get("details")
            if r["method"] in keep and isinstance(d, dict):
                out[r["method"]] = {k: d[k] for k in keep[r["method"]] if k in d}
        return out


def run_study(
    data: BenchmarkData | None = None,
    settings: StudySettings | None = None,
    *,
    log: Any = None,
) -> StudyResult:
    """Every method on the Cascaded Tanks benchmark under its protocol (module docstring).

    Parameters
    ----------
    data : BenchmarkData, optional
        Default :func:`nlsysid.io.load_cascaded_tanks` (the offline copy of the shared
        data).
    settings : StudySettings, optional
        Default ``StudySettings()`` (the full study); ``StudySettings.quick()`` for
        tests.
    log : callable, optional
        Progress messages (e.g. ``print``).

    Returns
    -------
    StudyResult
    """
    settings = StudySettings() if settings is None else settings
    data = io.load_cascaded_tanks() if data is None else data
    say = log or (lambda *_: None)
    train, test = data.train, data.test
    seq_prefit, seq_n3arx = np.random.SeedSequence(settings.seed).spawn(2)
    table = Table(data, settings.methods, say)
    mean_pred = np.full(test.n_samples, float(train.y.mean()))
    table.add("train_mean", LABELS["train_mean"], mean_pred, fit_seconds=0.0)

    greybox = d0 = hybrid = None
    n_init = table.n_init
    if {"nl2sq", "hybrid", "ksindyc", "sindyc"} & set(settings.methods):
        say("grey-box: pre-fit + NL2SQ ...")
        rng = np.random.default_rng(seq_prefit)
        greybox = table.run("nl2sq", _nl2sq, train, test, settings, rng, n_init)
    if "nl2sq_sqrt" in settings.methods:
        say("previous grey box (square-root outlets): pre-fit + NL2SQ ...")
        sqrt_settings = dataclasses.replace(
            settings, greybox_params=CascadedTanks.greybox_params
        )
        rng = np.random.default_rng(seq_prefit)
        table.run("nl2sq_sqrt", _nl2sq, train, test, sqrt_settings, rng, n_init)
    if greybox is not None:
        model = greybox.keep[0]
        out = attempt(greybox_delta0, model.plant_, train, model.x0_)
        d0 = out.value
        if out.error is not None:
            say(f"Δ0 of the grey box failed: {error_text(out.error)}")
    why = table.errors.get("nl2sq")
    if "hybrid" in settings.methods:
        say("hybrid grey box ...")
        got = table.run("hybrid", _hybrid, greybox, why, train, test, settings, n_init)
        hybrid = None if got is None else got.keep
    for name in ("ksindyc", "sindyc"):
        if name in settings.methods:
            say(f"{name} ...")
            table.run(
                name, _state_method, name, greybox, why, train, test, settings, n_init
            )
    if "ksindyc_output" in settings.methods:
        say("ksindyc from the output alone ...")
        table.run("ksindyc_output", _ksindyc_output, train, test, settings, n_init)
    if "n3arx" in settings.methods:
        say("n3arx ...")
        _n3arx(table, train, test, seq_n3arx, settings)
    for name in ("arx", "arx22"):
        if name in settings.methods:
            say(f"{name} ...")
            table.run(name, _arx, name, train, test, n_init)
    return StudyResult(
        table.rows,
        table.predictions,
        data,
        None if greybox is None else greybox.keep[0],
        None if greybox is None else greybox.keep[1],
        d0,
        settings,
        hybrid,
    )
