"""The Cascaded Tanks study: every method on measured data, under the benchmark's protocol.

Protocol (Schoukens, Mattsson, Wigren, Noël 2016; ``shared/data/README.md``)
----------------------------------------------------------------------------
* Train on the estimation record (1024 samples, Ts = 4 s) only; nothing of the test
  record's output is used by any fit or choice.
* Simulate the test record **freely** under its input. Both records start from the same
  unknown state, so the initial condition is estimated on the estimation record and used
  for both: the grey-box model's estimated ``x(0)``; for the NARX models (ARX, N3ARX) the
  first lagged outputs of the estimation record stand in for the test record's.
* Score the RMSE [V] over all 1024 test samples (the benchmark's figure of merit) and over
  the last 974 (``nonlinear-benchmarks`` 1.0.1 skips ``n_init = 50``), from the same
  simulation, beside the published numbers and the train-mean predictor.

Methods and how each meets measured data
----------------------------------------
* **NL2SQ** (:class:`nlsysid.identify.nl2sq.NL2SQ`) on the grey-box plant
  :class:`nlsysid.plants.cascaded_tanks.CascadedTanks` with ``estimate_x0=True``. Its
  residual is ``C x`` (linear output map), so the samples where the sensor clips (y at
  10 V) are left out of its training mask (there the model's level may exceed 10 V); its
  free run applies the plant's clip. Every simulation of NL2SQ integrates the 1023 input
  intervals one by one with LSODA (seconds per residual), so it is started from a
  **pre-fit**: a multi-start least-squares fit of the same model and initial state with a
  vectorised fixed-step RK4 simulator (:func:`prefit_greybox`, all finite-difference
  columns in one pass), which NL2SQ then polishes.
* **kSINDYc / SINDYc** regress on states, and the upper tank is not measured. They get an
  *estimated* state: ``x1`` from the free run of the NL2SQ-fitted grey-box model (an open
  loop observer), ``x2`` the measured level. The input changes at every sample, and the
  methods differentiate per input segment, so the record is refined to ``n_sub`` points
  per sample: ``u`` held (exact zero-order hold), ``x1`` from the grey-box run on the
  fine grid, ``x2`` a monotone cubic (PCHIP) interpolant of the measured level (the level
  is continuously differentiable: its derivative does not depend on ``u``). Samples
  within one interval of a clipped measurement are not trained on. kSINDYc's key terms
  ``sqrt(x1)``, ``sqrt(x2 + h0)``, the spills ``q1(x1)``, ``q2(x2)`` are evaluated with the
  fitted plant's offsets and overflow levels. The test free run starts from the grey-box
  estimate of the initial state.
* **ARX / N3ARX** on the estimation record's ``(u, y)`` directly.

Δ0 (CANM) is computed on the fitted grey-box plant around its operating point: the steady
state under the estimation record's mean input, with a step to it from one standard
deviation below and a PRBS over mean ± one standard deviation.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from nlsysid.data import Trajectory
from nlsysid.io import BenchmarkData
from nlsysid.plants.cascaded_tanks import CascadedTanks, batch_rhs
from nlsysid.signals import Excitation

#: published test RMSE [V] of free-run simulation (data README; the benchmark's papers)
PUBLISHED: tuple[dict[str, Any], ...] = (
    {"model": "best linear approximation (BLA)", "rmse": 0.757},
    {"model": "polynomial nonlinear state space (PNLSS)", "rmse": 0.450},
    {"model": "NLSS2", "rmse": 0.343},
    {"model": "3rd-degree Volterra (transient removed)", "rmse": 0.54},
    {
        "model": "ARX(2,2), least squares, simulated",
        "rmse": 0.70,
        "note": "about 0.70-0.72",
    },
    {"model": "train-mean predictor", "rmse": 2.13},
)
#: the bar to beat (PNLSS)
PNLSS_RMSE = 0.450
#: a measured level counts as clipped at or above this [V] (the sensor clips at 10 V)
CLIP_LEVEL = 9.99
#: methods of the study, in table order
METHODS = ("nl2sq", "ksindyc", "sindyc", "n3arx", "arx")
#: the grey-box pre-fit keeps a positive parameter within this factor of its start
_MAX_FACTOR = 1e6


# ---------------------------------------------------------------------- helpers


def clipped(y: NDArray, level: float = CLIP_LEVEL) -> NDArray:
    """Boolean mask of samples where the level sensor clips (``y >= level``)."""
    return np.asarray(y, dtype=float).reshape(len(y), -1)[:, 0] >= level


def rmse_pair(
    y_true: NDArray, y_pred: NDArray, n_init: int = 50
) -> tuple[float, float]:
    """RMSE over all samples and over ``[n_init:]`` (inf if the prediction diverged)."""
    a = np.asarray(y_true, dtype=float).reshape(-1)
    b = np.asarray(y_pred, dtype=float).reshape(-1)
    if not np.all(np.isfinite(b)):
        return math.inf, math.inf
    e = a - b
    return float(np.sqrt(np.mean(e**2))), float(np.sqrt(np.mean(e[n_init:] ** 2)))


# ---------------------------------------------------------------------- fast pre-fit


def simulate_rk4(
    plant: CascadedTanks,
    u: NDArray,
    x0: NDArray,
    dt: float,
    *,
    params: dict[str, NDArray] | None = None,
    n_sub: int = 4,
) -> NDArray:
    """Fixed-step RK4 free run of the grey-box model, for many parameter sets at once.

    Parameters
    ----------
    plant : CascadedTanks
        Parameters not in ``params`` (and ``overflow``).
    u : ndarray (N,) or (N, 1)
        Input, zero-order held over each interval.
    x0 : ndarray (2,) or (P, 2)
        Initial states.
    dt : float
        Sample time.
    params : dict of name -> ndarray (P,), optional
        Per-column parameter values.
    n_sub : int
        RK4 steps per sample interval (4: 1 s at Ts = 4 s, inside the stability limit of
        the 1/s weirs; the pre-fit's RMSE agrees with LSODA's to 1e-5 V).

    Returns
    -------
    ndarray (N, P, 2)
        States on the sample grid (before the clip).
    """
    u = np.asarray(u, dtype=float).reshape(-1)
    x0 = np.atleast_2d(np.asarray(x0, dtype=float))
    n_cols = x0.shape[0]
    p: dict[str, Any] = dict(plant.params)
    for k, v in (params or {}).items():
        v = np.asarray(v, dtype=float)
        p[k] = v
        n_cols = max(n_cols, v.size)
    x1 = np.broadcast_to(x0[:, 0], (n_cols,)).astype(float)
    x2 = np.broadcast_to(x0[:, 1], (n_cols,)).astype(float)
    h = dt / n_sub
    out = np.empty((u.size, n_cols, 2))
    ov = plant.overflow

    def f(a: NDArray, b: NDArray, uk: float) -> tuple[NDArray, NDArray]:
        return batch_rhs(p, a, b, uk, overflow=ov)

    with np.errstate(all="ignore"):
        for k, uk in enumerate(u.tolist()):
            out[k, :, 0] = x1
            out[k, :, 1] = x2
            for _ in range(n_sub):
                a1, a2 = f(x1, x2, uk)
                b1, b2 = f(x1 + 0.5 * h * a1, x2 + 0.5 * h * a2, uk)
                c1, c2 = f(x1 + 0.5 * h * b1, x2 + 0.5 * h * b2, uk)
                d1, d2 = f(x1 + h * c1, x2 + h * c2, uk)
                x1 = x1 + h / 6.0 * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
                x2 = x2 + h / 6.0 * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
    return out


@dataclass
class PrefitResult:
    """Outcome of :func:`prefit_greybox`.

    Attributes
    ----------
    plant : CascadedTanks
        The plant with the fitted parameters and ``x0`` the fitted initial state.
    x0 : ndarray (2,)
        Estimated initial state.
    rmse : float
        Training RMSE [V] on the fitted samples.
    starts : list of dict
        Per start: initial values, final cost, evaluations.
    seconds : float
        Wall time.
    """

    plant: CascadedTanks
    x0: NDArray
    rmse: float
    starts: list[dict[str, Any]] = field(default_factory=list)
    seconds: float = 0.0


def prefit_greybox(
    train: Trajectory,
    *,
    plant: CascadedTanks | None = None,
    mask: NDArray | None = None,
    params: Sequence[str] | None = None,
    n_starts: int = 4,
    spread: float = 0.5,
    max_nfev: int = 60,
    n_sub: int = 4,
    random_state: Any = 0,
) -> PrefitResult:
    """Multi-start output-error fit of the grey-box parameters and the initial state.

    Parameters
    ----------
    train : Trajectory
        Estimation record (``u``, ``y``; uniform grid).
    plant : CascadedTanks, optional
        Structure and start values (default ``CascadedTanks()``).
    mask : ndarray of bool, optional
        Samples whose residual counts (default: those where the sensor does not clip).
    params : sequence of str, optional
        Estimated parameters (default ``plant.greybox_params``).
    n_starts : int
        Starts: the plant's values, then ``n_starts - 1`` seeded perturbations (factor
        ``exp(spread * N(0, 1))`` on positive parameters, ``+- spread`` V on offsets).
    spread : float
        Size of the perturbations.
    max_nfev : int
        Function evaluations per start (trust-region reflective, scipy).
    n_sub : int
        RK4 steps per sample.
    random_state : int, Generator or None
        Seed of the perturbations.

    Returns
    -------
    PrefitResult
    """
    t0 = time.perf_counter()
    plant = CascadedTanks() if plant is None else plant
    names = tuple(plant.greybox_params if params is None else params)
    info = plant.param_info()
    dt = train.dt
    u = train.u[:, 0]
    y = train.y[:, 0]
    m = ~clipped(y) if mask is None else np.asarray(mask, dtype=bool)
    rng = np.random.default_rng(random_state)
    lo = np.array([float(info[n]["bounds"][0]) for n in names] + [0.0, -np.inf])
    hi = np.array([float(info[n]["bounds"][1]) for n in names] + [np.inf, np.inf])
    # parameters bounded below by 0 are fitted in log space (scale-free, positive);
    # offsets and the initial state as they are (x1(0) >= 0 by a bound)
    pos = lo[: len(names)] == 0.0
    log_z = np.r_[pos, False, False]
    ref = np.array([float(plant.params[n]) for n in names])
    # in log space a positive parameter stays within a factor 1e6 of its start: one the
    # record cannot identify (an overflow level the data never reach) otherwise drifts
    # until exp() overflows to inf, which no plant accepts
    span = math.log(_MAX_FACTOR)
    with np.errstate(divide="ignore"):
        log_ref = np.log(np.where(pos, ref, 1.0))
        log_hi = np.log(np.where(pos, hi[: len(names)], 1.0))
        lo_z = np.where(log_z, np.r_[log_ref - span, 0.0, 0.0], lo)
        hi_z = np.where(log_z, np.r_[np.minimum(log_hi, log_ref + span), 0.0, 0.0], hi)

    def unpack(z: NDArray) -> tuple[NDArray, NDArray]:
        with np.errstate(over="ignore"):
            th = np.where(
                pos, np.exp(np.where(pos, z[: len(names)], 0.0)), z[: len(names)]
            )
        return th, z[len(names) :]

    def pack(th: NDArray, x0: NDArray) -> NDArray:
        return np.concatenate([np.where(pos, np.log(np.where(pos, th, 1.0)), th), x0])

    def run(zs: NDArray) -> NDArray:
        # zs (P, n_z) -> outputs (N, P)
        with np.errstate(over="ignore"):
            ths = np.where(
                pos,
                np.exp(np.where(pos, zs[:, : len(names)], 0.0)),
                zs[:, : len(names)],
            )
        x0s = zs[:, len(names) :]
        x = simulate_rk4(
            plant,
            u,
            x0s,
            dt,
            params={n: ths[:, j] for j, n in enumerate(names)},
            n_sub=n_sub,
        )
        return np.minimum(x[:, :, 1], plant.y_max)

    # one batched run gives the residual and every finite-difference column (the cost
    # is per time step, hardly per column); least_squares asks for the Jacobian at the
    # point it has just evaluated, so it is cached
    cache: dict[str, NDArray] = {}

    def evaluate(z: NDArray) -> None:
        eps = 1e-6 * np.maximum(np.abs(z), 1.0)
        zs = np.tile(z, (z.size + 1, 1))
        zs[np.arange(1, z.size + 1), np.arange(z.size)] += eps
        out = run(zs)
        r = (out[:, 0] - y)[m]
        j = ((out[:, 1:] - out[:, [0]]) / eps)[m]
        cache["z"] = z.copy()
        cache["r"] = np.where(np.isfinite(r), r, 1e3)
        cache["j"] = np.where(np.isfinite(j), j, 0.0)

    def res(z: NDArray) -> NDArray:
        evaluate(z)
        return cache["r"]

    def jac(z: NDArray) -> NDArray:
        if "z" not in cache or not np.array_equal(cache["z"], z):
            evaluate(z)
        return cache["j"]

    # start of the initial state: the measured level, and the upper tank at the steady
    # state of the first input (its level is not measured)
    x1_start = float(plant.steady_state(train.u[0])[0])
    x0_ref = np.array([x1_start, y[0]])
    starts: list[dict[str, Any]] = []
    best: tuple[float, NDArray] | None = None
    for k in range(int(n_starts)):
        th = ref.copy()
        x0 = x0_ref.copy()
        if k > 0:
            g = rng.standard_normal(len(names) + 1)
            th = np.where(pos, th * np.exp(spread * g[:-1]), th + spread * g[:-1])
            x0[0] = x0[0] * math.exp(spread * g[-1])
        z0 = pack(th, x0)
        z0 = np.clip(z0, lo_z + 1e-9, hi_z - 1e-9)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = least_squares(
                res,
                z0,
                jac=jac,
                method="trf",
                bounds=(lo_z, hi_z),
                x_scale="jac",
                max_nfev=int(max_nfev),
            )
        th_f, x0_f = unpack(r.x)
        starts.append(
            {
                "start": k,
                "initial": dict(zip(names, map(float, th), strict=True)),
                "final": dict(zip(names, map(float, th_f), strict=True)),
                "x0": x0_f.tolist(),
                "cost": float(r.cost),
                "nfev": int(r.nfev),
            }
        )
        if best is None or r.cost < best[0]:
            best = (float(r.cost), r.x)
    assert best is not None
    th_f, x0_f = unpack(best[1])
    fitted = plant.replace(
        **dict(zip(names, map(float, th_f), strict=True)), x0=tuple(map(float, x0_f))
    )
    rmse = float(np.sqrt(2.0 * best[0] / max(int(m.sum()), 1)))
    return PrefitResult(fitted, x0_f, rmse, starts, time.perf_counter() - t0)


# ---------------------------------------------------------------------- settings


@dataclass(frozen=True)
class StudySettings:
    """Settings of :func:`run_study` (``quick()`` gives the small ones tests use).

    Parameters
    ----------
    methods : tuple of str
        Methods to run (subset of :data:`METHODS`, plus ``"arx22"``: ARX with the
        published orders na = nb = 2).
    seed : int
        Root seed; split with ``SeedSequence`` into the pre-fit starts and one stream per
        N3ARX seed.
    n3arx_seeds : int
        N3ARX fits with different seeds (the table shows their mean; all are kept).
    prefit_starts, prefit_nfev : int
        Multi-start pre-fit of the grey-box model (:func:`prefit_greybox`).
    nl2sq_nfev : int
        Residual evaluations of the NL2SQ polish (each is one LSODA sensitivity solve).
    n_sub : int
        Points per sample interval of the refined record kSINDYc/SINDYc regress on
        (>= 13 so every input interval holds a 6th-order stencil with end points dropped).
    ksindyc, sindyc, n3arx : dict
        Hyperparameters passed to the methods.
    """

    methods: tuple[str, ...] = (*METHODS, "arx22")
    seed: int = 0
    n3arx_seeds: int = 3
    prefit_starts: int = 4
    prefit_nfev: int = 60
    nl2sq_nfev: int = 20
    n_sub: int = 16
    ksindyc: dict[str, Any] = field(default_factory=dict)
    sindyc: dict[str, Any] = field(default_factory=dict)
    # simulation-error fine-tuning: the benchmark scores free runs, and N3ARX keeps the
    # checkpoint with the best validation free run on the estimation record
    n3arx: dict[str, Any] = field(default_factory=lambda: {"finetune_steps": 300})

    def __post_init__(self) -> None:
        """Every setting checked before any work (names the field)."""
        from nlsysid.identify.base import IdentificationError
        from nlsysid.methods import get as get_method

        known = (*METHODS, "arx22")
        bad = [m for m in self.methods if m not in known]
        if bad or not self.methods:
            raise ValueError(
                f"methods: unknown method(s) {bad} (known: {list(known)})"
                if bad
                else "methods: empty"
            )
        seed = self.seed
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f"seed: expected a non-negative integer, got {seed!r}")
        for key, low in (
            ("n3arx_seeds", 1),
            ("prefit_starts", 1),
            ("prefit_nfev", 1),
            ("nl2sq_nfev", 1),
            ("n_sub", 13),
        ):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                raise ValueError(f"{key}: expected an integer >= {low}, got {v!r}")
        # the methods' own hyperparameter checks (no data needed)
        for key in ("ksindyc", "sindyc", "n3arx"):
            try:
                get_method(key, **getattr(self, key)).check_params()
            except (TypeError, IdentificationError) as err:
                raise ValueError(f"{key}: {err}") from err

    @classmethod
    def quick(cls, **changes: Any) -> StudySettings:
        """Small settings (tests, notebooks): one pre-fit start, short NL2SQ polish, a
        short λ sweep, a small N3ARX."""
        base = cls(
            n3arx_seeds=1,
            prefit_starts=1,
            prefit_nfev=15,
            nl2sq_nfev=2,
            ksindyc={"n_coarse": 4, "n_fine": 0},
            sindyc={"n_coarse": 4, "n_fine": 0},
            n3arx={"lag_grid": (2,), "width_grid": (8,), "epochs": 30, "patience": 5},
        )
        return dataclasses.replace(base, **changes)


# ---------------------------------------------------------------------- the methods


def fit_greybox(
    train: Trajectory,
    settings: StudySettings,
    *,
    plant: CascadedTanks | None = None,
    rng: Any = None,
) -> tuple[Any, PrefitResult]:
    """Pre-fit (multi-start RK4) then NL2SQ with an estimated initial state.

    The clipped samples are left out of both fits' residuals. Returns the fitted
    :class:`~nlsysid.identify.nl2sq.NL2SQ` (its ``plant_`` and ``x0_``) and the pre-fit.
    """
    from nlsysid import methods

    mask = ~clipped(train.y)
    pre = prefit_greybox(
        train,
        plant=plant,
        mask=mask,
        n_starts=settings.prefit_starts,
        max_nfev=settings.prefit_nfev,
        random_state=rng,
    )
    model = methods.get(
        "nl2sq",
        plant=pre.plant,  # start values: the pre-fit's; x0 start: the pre-fit's
        estimate_x0=True,
        perturbation=0.0,
        max_nfev=settings.nl2sq_nfev,
        rtol=1e-6,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model.fit(train, mask)
    return model, pre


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
    from scipy.interpolate import PchipInterpolator

    from nlsysid.simulate import simulate

    n = record.n_samples
    dt = record.dt
    t = np.arange((n - 1) * n_sub + 1) * (dt / n_sub) + record.t[0]
    u = np.repeat(record.u, n_sub, axis=0)[: t.size]
    xg = simulate(plant, t, u, x0, check_input=False).x
    x2 = PchipInterpolator(record.t, record.y[:, 0])(t) if measured_level else xg[:, 1]
    x = np.column_stack([xg[:, 0], x2])
    bad = np.zeros(t.size, dtype=bool)
    for k in np.flatnonzero(clipped(record.y)) if measured_level else []:
        bad[max(0, (k - 1) * n_sub) : min(t.size, (k + 1) * n_sub + 1)] = True
    traj = Trajectory(
        t=t,
        u=u,
        y=x[:, [1]],
        x=x,
        name=f"{record.name}_refined",
        meta=dict(record.meta),
    )
    return traj, ~bad


def fit_state_method(
    name: str,
    greybox: CascadedTanks,
    x0: NDArray,
    train: Trajectory,
    test: Trajectory,
    settings: StudySettings,
) -> tuple[Any, NDArray, dict[str, Any]]:
    """kSINDYc or SINDYc on the estimated state; its free run on the test record.

    The free run starts from the grey-box estimate ``x0`` and is computed on the refined
    test grid (every ``n_sub``-th sample is kept: the same zero-order-hold run; the
    refined grid gives the SINDy free run its per-sample evaluation budget). The output
    is the state ``x2`` through the sensor's clip ``min(x2, y_max)``.
    """
    from nlsysid import methods

    fine_train, mask = refine_record(greybox, x0, train, settings.n_sub)
    kw = dict(getattr(settings, name, {}) or {})
    model = methods.get(name, plant=greybox, **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model.fit(fine_train, mask)
    fine_test, _ = refine_record(
        greybox, x0, test, settings.n_sub, measured_level=False
    )
    sim = model.simulate(fine_test)
    y = np.asarray(sim.y, dtype=float)[:: settings.n_sub, 0]
    info = {"status": sim.meta.get("status", "ok"), "equations": model.equations(4)}
    if info["status"] != "ok":
        info["message"] = sim.meta.get("message", "")
    return model, np.minimum(y, greybox.y_max), info


def fit_narx(
    name: str, train: Trajectory, test: Trajectory, **hyper: Any
) -> tuple[Any, NDArray, dict[str, Any]]:
    """ARX or N3ARX on ``(u, y)``; free run on the test record from the estimation
    record's first ``n_warmup_`` outputs (the shared initial state; no test output is
    used)."""
    from nlsysid import methods

    model = methods.get(name, **hyper)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model.fit(train)
    nw = int(model.n_warmup_)
    start = test.with_(y=np.vstack([train.y[:nw], test.y[nw:]]))
    sim = model.simulate(start)
    info = {"status": sim.meta.get("status", "ok"), "n_warmup": nw}
    summ = model.summary()
    for k in ("na", "nb", "width", "equation"):
        if k in summ:
            info[k] = summ[k]
    return model, np.asarray(sim.y, dtype=float)[:, 0], info


@dataclass(frozen=True, kw_only=True)
class RecordedInput(Excitation):
    """A measured input record as an excitation (Δ0 under the benchmark's own input)."""

    name: ClassVar[str] = "recorded"
    values: tuple[float, ...] = ()

    def sample(
        self, t: NDArray, *, plant: Any = None, rng: np.random.Generator | None = None
    ) -> NDArray:
        """The recorded samples (the grid must have as many points)."""
        if len(t) != len(self.values):
            raise ValueError(
                f"recorded input has {len(self.values)} samples, the grid {len(t)}"
            )
        return np.asarray(self.values, dtype=float)[:, None]


def greybox_delta0(
    plant: CascadedTanks, train: Trajectory, x0: NDArray
) -> dict[str, Any]:
    """Δ0 (CANM, default reading) of the fitted grey-box plant around its operating point.

    The operating point is the steady state under the estimation record's mean input
    ``u_m``; ``s`` is the input's standard deviation. Three excitations: a step ``u_m - s
    -> u_m`` from rest, a PRBS on ``[u_m - s, u_m + s]`` (clock 200 s, seed 0), and the
    estimation record's own input from the estimated initial state (window: the record).
    """
    from nlsysid import canm
    from nlsysid.signals import PRBS, Step

    u = train.u[:, 0]
    um, us = float(u.mean()), float(u.std())
    base = plant.replace(
        u_init=(um - us,),
        u_nom=(um,),
        prbs_range=(um - us, um + us),
        x0=tuple(map(float, plant.steady_state([um - us]))),
        dt=train.dt,
        horizon=float(train.t[-1] - train.t[0]),
    )
    out: dict[str, Any] = {
        "operating_input": um,
        "operating_state": base.steady_state([um]).tolist(),
    }
    runs = {
        "step": (base, Step()),
        "prbs": (base, PRBS()),
        "recorded": (
            base.replace(
                x0=tuple(map(float, x0)), prbs_range=(float(u.min()), float(u.max()))
            ),
            RecordedInput(values=tuple(map(float, u))),
        ),
    }
    for key, (p, exc) in runs.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = canm.delta0(p, exc, seed=0)
        out[key] = {
            "delta0": float(r.delta0),
            "class": r.level,
            "case": r.case,
            "t_f": float(r.t_f),
        }
    out["delta0"] = out["step"]["delta0"]
    out["class"] = out["step"]["class"]
    return out


# ---------------------------------------------------------------------- the study


@dataclass
class StudyResult:
    """Everything :func:`run_study` measured.

    Attributes
    ----------
    rows : list of dict
        One per method (and the train-mean predictor): ``method``, ``label``,
        ``rmse_1024``, ``rmse_974``, ``status``, ``fit_seconds``, ``details``.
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
    """

    rows: list[dict[str, Any]]
    predictions: dict[str, NDArray]
    data: BenchmarkData
    greybox: Any
    prefit: PrefitResult | None
    delta0: dict[str, Any] | None
    settings: StudySettings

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
                "train on the estimation record; free-run simulation of the test record "
                "from the initial state estimated on the estimation record; RMSE [V] "
                "over all 1024 test samples and over the last 974 (nonlinear-benchmarks "
                "n_init = 50), from the same simulation"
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
                    "rmse_974": num(r["rmse_974"]),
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
        return out


#: errors a method's fit may raise on these data: recorded as a failed row of the study
#: (programming errors, NotImplementedError and RecursionError among them, still raise)
GUARDED = (ValueError, ArithmeticError, np.linalg.LinAlgError, RuntimeError)


def _guarded(err: Exception) -> bool:
    return not isinstance(err, NotImplementedError | RecursionError)


def _row(
    method: str, label: str, y_true: NDArray, y: NDArray, **extra: Any
) -> dict[str, Any]:
    a, b = rmse_pair(y_true, y)
    row = {"method": method, "label": label, "rmse_1024": a, "rmse_974": b}
    row.update(extra)
    row.setdefault("status", "ok" if math.isfinite(a) else "diverged")
    return row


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
        Default ``StudySettings()`` (the full study, a few minutes on two cores);
        ``StudySettings.quick()`` for tests.
    log : callable, optional
        Progress messages (e.g. ``print``).

    Returns
    -------
    StudyResult
    """
    from nlsysid import io

    settings = StudySettings() if settings is None else settings
    data = io.load_cascaded_tanks() if data is None else data
    say = log or (lambda *_: None)
    train, test = data.train, data.test
    y_true = test.y[:, 0]
    unknown = set(settings.methods) - {*METHODS, "arx22"}
    if unknown:
        raise ValueError(
            f"unknown method(s) {sorted(unknown)}; known: {[*METHODS, 'arx22']}"
        )
    ss = np.random.SeedSequence(settings.seed)
    seq_prefit, seq_n3arx = ss.spawn(2)
    rows: list[dict[str, Any]] = []
    preds: dict[str, NDArray] = {}

    def failed(name: str, label: str, err: Exception, seconds: float = 0.0) -> None:
        """A method that raised is a row of the table (status failed), not the end of
        the study: the methods already fitted are kept."""
        say(f"{name} failed: {type(err).__name__}: {err}")
        rows.append(
            {
                "method": name,
                "label": label,
                "rmse_1024": math.inf,
                "rmse_974": math.inf,
                "status": "failed",
                "fit_seconds": float(seconds),
                "details": {"error": f"{type(err).__name__}: {err}"},
            }
        )
        preds[name] = np.full(test.n_samples, np.nan)

    mean_pred = np.full(test.n_samples, float(train.y.mean()))
    rows.append(
        _row("train_mean", "train-mean predictor", y_true, mean_pred, fit_seconds=0.0)
    )
    preds["train_mean"] = mean_pred

    greybox = pre = d0 = None
    greybox_error: Exception | None = None
    needs_greybox = {"nl2sq", "ksindyc", "sindyc"} & set(settings.methods)
    nl2sq_label = "NL2SQ grey box (overflow, offsets, estimated x0)"
    if needs_greybox:
        say("grey-box: pre-fit + NL2SQ ...")
        t0 = time.perf_counter()
        try:
            greybox, pre = fit_greybox(
                train, settings, rng=np.random.default_rng(seq_prefit)
            )
        except GUARDED as err:
            if not _guarded(err):
                raise
            greybox_error = err
            if "nl2sq" in settings.methods:
                failed("nl2sq", nl2sq_label, err, time.perf_counter() - t0)
        secs = time.perf_counter() - t0
    if greybox is not None:
        sim = greybox.simulate(test)
        y = np.asarray(sim.y, dtype=float)[:, 0]
        if "nl2sq" in settings.methods:
            rows.append(
                _row(
                    "nl2sq",
                    nl2sq_label,
                    y_true,
                    y,
                    status=sim.meta.get("status", "ok"),
                    fit_seconds=secs,
                    details={
                        "prefit_rmse_train": pre.rmse,
                        "prefit_seconds": pre.seconds,
                    },
                )
            )
            preds["nl2sq"] = y
        try:
            d0 = greybox_delta0(greybox.plant_, train, greybox.x0_)
        except GUARDED as err:
            if not _guarded(err):
                raise
            say(f"Δ0 of the grey box failed: {type(err).__name__}: {err}")
    for name, label in (
        ("ksindyc", "kSINDYc on the grey-box state estimate"),
        ("sindyc", "SINDYc on the grey-box state estimate"),
    ):
        if name not in settings.methods:
            continue
        if greybox is None:  # it regresses on the grey-box state estimate
            failed(
                name, label, RuntimeError(f"the grey-box fit failed: {greybox_error}")
            )
            continue
        say(f"{name} ...")
        t0 = time.perf_counter()
        try:
            _, y, info = fit_state_method(
                name, greybox.plant_, greybox.x0_, train, test, settings
            )
        except GUARDED as err:
            if not _guarded(err):
                raise
            failed(name, label, err, time.perf_counter() - t0)
            continue
        rows.append(
            _row(
                name,
                label,
                y_true,
                y,
                status=info["status"],
                fit_seconds=time.perf_counter() - t0,
                details=info,
            )
        )
        preds[name] = y
    if "n3arx" in settings.methods:
        say("n3arx ...")
        ys, scores, infos, secs = [], [], [], []
        for seq in seq_n3arx.spawn(int(settings.n3arx_seeds)):
            t0 = time.perf_counter()
            try:
                _, y, info = fit_narx(
                    "n3arx",
                    train,
                    test,
                    random_state=int(seq.generate_state(1)[0]),
                    **settings.n3arx,
                )
            except GUARDED as err:
                if not _guarded(err):
                    raise
                y = np.full(test.n_samples, np.nan)
                info = {"status": "failed", "error": f"{type(err).__name__}: {err}"}
                say(f"n3arx failed: {info['error']}")
            secs.append(time.perf_counter() - t0)
            ys.append(y)
            scores.append(rmse_pair(y_true, y))
            infos.append(info)
        a = np.array([s[0] for s in scores])
        b = np.array([s[1] for s in scores])
        rows.append(
            {
                "method": "n3arx",
                "label": f"N3ARX (mean of {len(ys)} seed{'s' if len(ys) > 1 else ''})",
                "rmse_1024": float(np.mean(a)),
                "rmse_974": float(np.mean(b)),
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
        preds["n3arx"] = ys[0]
    for name, label, hyper in (
        ("arx", "ARX (lags chosen on the estimation record)", {}),
        ("arx22", "ARX(2,2)", {"na": 2, "nb": 2}),
    ):
        if name not in settings.methods:
            continue
        say(f"{name} ...")
        t0 = time.perf_counter()
        try:
            model, y, info = fit_narx("arx", train, test, **hyper)
        except GUARDED as err:
            if not _guarded(err):
                raise
            failed(name, label, err, time.perf_counter() - t0)
            continue
        if name == "arx":
            label = (
                f"ARX({model.na_},{model.nb_}), lags chosen on the estimation record"
            )
        rows.append(
            _row(
                name,
                label,
                y_true,
                y,
                status=info["status"],
                fit_seconds=time.perf_counter() - t0,
                details=info,
            )
        )
        preds[name] = y
    return StudyResult(rows, preds, data, greybox, pre, d0, settings)


# ---------------------------------------------------------------------- table and figure


def results_frame(result: StudyResult) -> Any:
    """Our rows and the published ones in one tidy frame, sorted by RMSE (1024).

    Columns: ``source`` ("ours"/"published"), ``model``, ``method``, ``rmse_1024``,
    ``rmse_974``, ``status``.
    """
    import pandas as pd

    ours = [
        {
            "source": "ours",
            "model": r["label"],
            "method": r["method"],
            "rmse_1024": r["rmse_1024"],
            "rmse_974": r["rmse_974"],
            "status": r["status"],
        }
        for r in result.rows
    ]
    pub = [
        {
            "source": "published",
            "model": p["model"] + (f" ({p['note']})" if "note" in p else ""),
            "method": "",
            "rmse_1024": p["rmse"],
            "rmse_974": math.nan,
            "status": "",
        }
        for p in PUBLISHED
    ]
    frame = pd.DataFrame(ours + pub)
    return frame.sort_values("rmse_1024", kind="stable").reset_index(drop=True)


def results_markdown(result: StudyResult) -> str:
    """The results table in Markdown, with the protocol and Δ0 below it."""
    frame = results_frame(result)
    lines = [
        "| model | source | test RMSE [V], all 1024 | test RMSE [V], last 974 | status |",
        "|---|---|---:|---:|---|",
    ]
    for r in frame.itertuples(index=False):
        a = (
            f"{r.rmse_1024:.3f}"
            if math.isfinite(r.rmse_1024)
            else ("failed" if r.status == "failed" else "diverged")
        )
        b = f"{r.rmse_974:.3f}" if math.isfinite(r.rmse_974) else "—"
        name = f"**{r.model}**" if r.source == "ours" else r.model
        lines.append(f"| {name} | {r.source} | {a} | {b} | {r.status} |")
    best = result.best()
    lines += [
        "",
        "Protocol: trained on the estimation record only; free-run simulation of the test "
        "record from the initial state estimated on the estimation record (no test output "
        "used); RMSE over all 1024 test samples (the benchmark's figure of merit) and over "
        "the last 974 (`nonlinear-benchmarks` skips 50), from the same simulation. "
        "Published values are over all 1024 samples.",
        "",
        f"Best of ours: {best['label']} at {best['rmse_1024']:.3f} V "
        f"({'below' if best['rmse_1024'] < PNLSS_RMSE else 'not below'} the PNLSS "
        f"{PNLSS_RMSE:.3f} V).",
    ]
    if result.delta0 is not None:
        d = result.delta0
        lines += [
            "",
            f"Δ0 (CANM, default reading) of the fitted grey-box plant around its operating "
            f"point (u = {d['operating_input']:.2f} V): step {d['step']['delta0']:.3f} "
            f"({d['step']['class']}), PRBS {d['prbs']['delta0']:.3f} "
            f"({d['prbs']['class']}), the estimation record's input "
            f"{d['recorded']['delta0']:.3f} ({d['recorded']['class']}).",
        ]
    if result.settings != StudySettings():
        lines += ["", "_Settings differ from the full study (quick or custom run)._"]
    return "\n".join(lines) + "\n"


#: legend labels of the figure
_SHORT = {
    "nl2sq": "NL2SQ grey box",
    "ksindyc": "kSINDYc",
    "sindyc": "SINDYc",
    "n3arx": "N3ARX",
    "arx": "ARX",
    "arx22": "ARX(2,2)",
    "train_mean": "train mean",
}


def plot_test_record(result: StudyResult, methods: Sequence[str] | None = None) -> Any:
    """Measured vs simulated test output [V] over time [s], with the error below.

    Returns a ``matplotlib.figure.Figure`` (never saved here).
    """
    from matplotlib.figure import Figure

    test = result.data.test
    t = test.t
    y = test.y[:, 0]
    show = [
        m
        for m in (methods or ("nl2sq", "ksindyc", "n3arx", "arx"))
        if m in result.predictions
    ]
    fig = Figure(figsize=(8.0, 5.5), layout="constrained")
    ax, ax_e = fig.subplots(2, 1, sharex=True, height_ratios=(3, 1.3))
    ax.plot(t, y, color="0.15", lw=1.6, label="measured")
    for i, m in enumerate(show):
        yp = result.predictions[m]
        # the RMSE of the curve drawn (N3ARX: its first seed; the table has the mean)
        score = rmse_pair(y, yp)[0]
        name = _SHORT.get(m, m) + (" (first seed)" if m == "n3arx" else "")
        status = next(
            (r.get("status") for r in result.rows if r.get("method") == m), None
        )
        lab = (
            f"{name}: RMSE {score:.3f} V"
            if math.isfinite(score)
            else f"{name}: {'failed' if status == 'failed' else 'diverged'}"
        )
        ax.plot(t, yp, lw=1.0, color=f"C{i}", ls="-" if i == 0 else "--", label=lab)
        ax_e.plot(t, yp - y, lw=0.8, color=f"C{i}")
    ax.axhline(10.0, color="0.6", lw=0.6, ls=":")
    ax.set_ylabel("lower-tank level y [V]")
    fig.suptitle("Cascaded Tanks: test record, free-run simulation", fontsize="medium")
    fig.legend(loc="outside lower center", fontsize="small", frameon=False, ncol=3)
    ax_e.axhline(0.0, color="0.15", lw=0.6)
    ax_e.set_ylabel("error [V]")
    ax_e.set_xlabel("time t [s]")
    return fig
