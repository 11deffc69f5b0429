"""NL2SQ: grey-box output-error fit of a plant's physical parameters (paper §3.2).

The model is the plant itself with its uncertain parameters ``theta`` (``plant.greybox_params``:
three-tank ``c12, c23, c3``; CSTR ``hA, k0, E_over_R``; heat exchanger ``UA``; bioreactor
``mu_max, Km, K1``; column ``alpha``) left free. For a trial ``theta`` the plant
``plant.replace(**theta)`` is simulated freely under the training input from the record's
initial state, and the residuals (paper Eqs. 20-21) are the simulated minus the measured
outputs at the training samples (:mod:`~nlsysid.identify.nl2sq.residuals`).
Levenberg–Marquardt (Eqs. 25-26, scipy's MINPACK ``lm``) minimises their sum of squares
(Eqs. 18-19) from each start (:mod:`~nlsysid.identify.nl2sq.multistart`,
:mod:`~nlsysid.identify.nl2sq.solvers`) with the Jacobian (Eq. 23) from forward
sensitivities (:mod:`nlsysid.identify.sensitivity`): one stacked integration of the state and
``dx/dtheta`` gives the residuals *and* the Jacobian, where a finite-difference Jacobian needs
one extra integration per parameter.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from nlsysid.data import Trajectory
from nlsysid.identify import constraints as c
from nlsysid.identify.base import IdentificationError, Identifier
from nlsysid.identify.nl2sq.multistart import (
    check_starts,
    minima_note,
    run_starts,
    start_values,
)
from nlsysid.identify.nl2sq.parameters import (
    check_initial_guess,
    parameter_bounds,
    parameter_names,
)
from nlsysid.identify.nl2sq.residuals import _FitContext, free_run
from nlsysid.identify.nl2sq.solvers import SOLVERS
from nlsysid.identify.nl2sq.uncertainty import uncertainty
from nlsysid.identify.sensitivity import SCHEMES
from nlsysid.mismatch import MismatchError, check_mismatch, mismatched_plant
from nlsysid.plants.base import Plant

_METHODS = ("lm", "trf", "dogbox")
#: default right-hand-side evaluations per sample of one integration (beyond the fixed
#: allowance): far above what a fit of the paper plants spends, so it stops only a
#: trial parameter set on which the integrator crawls
RHS_EVALS_PER_SAMPLE = 200
_NAME = c.InstanceOf((str,), "a parameter name")
_POSITIVE = c.Interval("real", 0, None, closed="neither")


class NL2SQ(Identifier):
    """Grey-box nonlinear least squares (Levenberg–Marquardt) on the simulation error.

    Parameters
    ----------
    plant : Plant
        The model structure, with the reference (for simulated data: true) parameter
        values; required.
    params : sequence of str or None
        Parameters to estimate; default ``plant.greybox_params``.
    perturbation : float
        Size of the seeded perturbation of the start from the plant's values: with
        ``perturbation_kind="sign"`` (default) ``theta0_j = theta_j (1 + perturbation s_j)``,
        ``s_j = +-1`` with probability 1/2 each (every parameter exactly 30 % off by
        default); with ``"uniform"`` ``s_j ~ U[-1, 1]``. A start outside the parameter's
        admissible range is moved to the midpoint between the value and the bound crossed.
        Must be > 0 when ``n_starts > 1``.
    perturbation_kind : {"sign", "uniform"}
        Distribution of ``s`` (see ``perturbation``).
    random_state : int, Generator or None
        Seed of the start perturbations (``numpy.random.default_rng``; one generator
        draws every start, one after another).
    n_starts : int
        Multi-start: fits from this many distinct seeded starts and keeps the lowest cost
        (ties: the earliest start). Every start differs from the others by at least
        ``MIN_SEPARATION`` (0.1) times ``perturbation`` relative to the centre in some
        parameter; ``"sign"`` uses the ``2**p`` sign patterns without repeats and, once
        they are used up (one parameter: after two starts), draws the further starts as
        ``"uniform"`` (:func:`~nlsysid.identify.nl2sq.multistart.start_values`). The
        first start does not depend on ``n_starts``, and more starts keep the earlier
        ones.
    initial_guess : dict or None
        Explicit start values ``{name: value}``: the first start uses them unperturbed,
        later starts perturb around them; parameters it omits are perturbed from the
        plant's values as usual.
    bounds : None, "metadata" or dict
        None (default): unbounded, ``method="lm"``. ``"metadata"``: each parameter's
        admissible range ``plant.param_info()[name]["bounds"]``; a dict ``{name: (lo,
        hi)}`` overrides it for the names it holds. With bounds ``method="trf"``. Finite
        lower bounds are built into the parameterisation (so they always hold); upper
        bounds go to ``trf``.
    method : {None, "lm", "trf", "dogbox"}
        scipy ``least_squares`` method; None chooses ``lm`` unbounded, ``trf`` bounded.
    estimate_x0 : bool
        Also estimate the initial state (for measured data without states; default False:
        the record's ``x[0]`` when it has states, else ``plant.x0``).
    jacobian : {"sensitivity", "2-point", "3-point"}
        ``"sensitivity"``: forward sensitivities, one stacked integration per residual and
        Jacobian. The difference schemes hand the residual alone to scipy (its default
        ``"2-point"`` costs one extra integration per parameter), for comparison.
    diff_step : float or None
        scipy's ``diff_step`` for the difference schemes.
    sensitivity_error_control : bool
        Include the sensitivities in the integrator's error test (default False, as in
        CVODES: the state's step sequence carries them).
    rtol, atol : float
        Integrator tolerances; ``atol`` is multiplied by ``plant.scale``.
    ftol, xtol, gtol : float
        Termination tolerances of ``least_squares``.
    max_nfev : int or None
        Residual evaluations per start at most (None: scipy's default).
    initial_step : float
        First trust-region radius in the free variables (log units: 0.3 lets the first
        step change a parameter by about 30 %, the size of the start error). A large
        first step can throw the CSTR kinetics into extinction or runaway, where the
        output no longer depends on ``k0`` and ``E_over_R`` (a 30 % change of ``E/R``
        alone changes the rate 900-fold), so the first step is kept to the start error.
    rhs_difference : {"analytic", "forward", "central"}
        How the sensitivities' forcing ``df/dtheta`` at fixed state is formed
        (:class:`nlsysid.identify.sensitivity.ParameterDerivative`): ``"analytic"``
        (default) in closed form for the parameters in ``plant.analytic_params`` (every
        default grey-box parameter of the five paper plants) and by forward differences
        for any other; ``"forward"`` / ``"central"`` difference ``rhs`` for every
        parameter (one or two extra ``rhs`` calls per parameter and right-hand-side
        evaluation).
    rel_step : float or None
        Relative step of those differences (None: 1e-7 forward, 1e-5 central).
    max_rhs_evals_per_sample : int or None
        Evaluation budget of one integration: ``EVALS_FIXED`` (2000) plus this many
        right-hand-side evaluations per sample of the record (a stiff or crawling trial
        parameter set stops and counts as a blow-up; :mod:`~nlsysid.identify.nl2sq.budget`).
        A count, so a fit is the same on a loaded machine and an idle one; None: no limit.
    mismatch_param : str or None
        Model mismatch, a wrong parameter: this parameter (one NL2SQ does not estimate)
        is fixed at ``mismatch_factor`` times its value in ``plant`` in the model fitted
        (:func:`nlsysid.mismatch.mismatched_plant`); ``"declared"``: the plant's entry
        of :data:`nlsysid.mismatch.WRONG_PARAMS`. None (default): exact.
    mismatch_factor : float
        The wrong parameter's value relative to the true one (e.g. 0.8 or 1.2).
    mechanism : str or None
        Model mismatch, a simplified mechanism: one of those :data:`nlsysid.mismatch.MECHANISMS`
        declares for the plant (e.g. the CSTR's ``"linear_arrhenius"``; ``"declared"``:
        the plant's first). None (default): the plant's own equations.
    max_seconds : float or None
        Wall-clock safety valve of one integration (None, default: off). A fit it
        stops depends on the machine's load: every firing is counted
        (``n_clock_stops_``) and tags the run (:meth:`run_tags`).

    Attributes
    ----------
    plant_ : Plant
        The model with the fitted parameters (the plant itself, or the mismatched model).
    params_ : dict
        Fitted values ``{name: value}``.
    std_errors_ : dict
        Standard errors from ``cov = s^2 (J^T J)^{-1}``, ``s^2 = SSR / (m - p)`` at the
        solution (delta method through the parameterisation).
    correlation_ : ndarray (p, p)
        Parameter correlation matrix (CSTR: ``k0`` and ``E_over_R`` are nearly collinear,
        only ``k0 exp(-E/(R T))`` over the visited temperatures is well determined).
    x0_ : ndarray (n_x,)
        Initial state of records without states (estimated when ``estimate_x0``).
    initial_params_ : dict
        Start values of the best start.
    method_used_ : str
        ``least_squares`` method that ran ("lm" or "trf").
    n_ode_solves_ : int
        ODE integrations over the whole fit (all starts; a stacked state + sensitivity
        integration counts as one).
    nfev_, njev_ : int
        Residual and Jacobian evaluations (all starts).
    cost_ : float
        Final ``0.5 * sum r^2`` in scaled units (residuals divided by the output's std).
    starts_ : list of dict
        One row per start: ``initial`` and ``final`` values, ``cost``, evaluations,
        scipy's ``status`` and ``converged`` (False: stopped by ``max_nfev``), the
        ``minimum`` it ended in (0: the best start's), its ``distance`` (largest relative
        parameter difference) from the best start's final values and its ``cost_ratio``
        to the best cost.
    best_start_ : int
        Index of the kept start.
    n_distinct_minima_ : int
        Minima the starts ended in: two end points are one minimum when their costs
        agree within ``MINIMUM_COST_RTOL`` (1e-4) relative, or 1e-10 per residual, and
        their parameters within ``MINIMUM_PARAM_RTOL`` (1e-2) relative
        (:func:`~nlsysid.identify.nl2sq.multistart.label_minima`).
    multistart_note_ : str
        The plain statement of where the starts ended (``summary()["multistart"]``).
    result_ : OptimizeResult
        scipy's result of the best start.
    fit_seconds_ : float
        Wall time of the fit.
    n_count_stops_, n_clock_stops_ : int
        Integrations of the fit stopped by the evaluation budget and by the wall-clock
        valve (each one a rejected trial step, or a failed start).
    n_warmup_ : int
        1 (the initial state).

    Notes
    -----
    Paper Eqs. 18-26. Residuals ``r_j = (y_model(t_j) - y(t_j)) / sigma`` at the training
    samples, ``sigma`` the std of the training output (per channel). ``lm`` solves
    ``(J^T J + mu D) h = -J^T r`` (Eq. 25, with MINPACK's diagonal scaling ``D``) and adapts
    the damping ``mu`` by a trust region. The forward sensitivities ``dS/dt = A S +
    df/dtheta`` use the plant's analytic ``A = df/dx``. A trial set that leaves the
    admissible range, or whose simulation fails or blows up, gets residuals
    ``PENALTY = 1e3`` (the step is rejected), never an exception.

    References
    ----------
    K. Madsen, H. B. Nielsen, O. Tingleff, *Methods for Non-Linear Least Squares
    Problems*, IMM DTU (2004) (the paper's [35]); J. J. Moré, "The Levenberg–Marquardt
    algorithm: implementation and theory", Lecture Notes in Math. 630 (1978); MATLAB
    ``nlgreyest`` (anchors.md); A. C. Hindmarsh et al., "SUNDIALS", ACM TOMS 31 (2005)
    (forward sensitivities, CVODES).
    """

    name = "nl2sq"
    # the input enters through the plant's balances, not through fitted coefficients
    learns_input_map = False

    _parameter_constraints: ClassVar[dict[str, Any]] = {
        "plant": [None, c.InstanceOf((Plant,), "a Plant")],
        "params": [None, _NAME, c.Sequence(_NAME)],
        "perturbation": [c.Interval("real", 0, 1, closed="left")],
        "perturbation_kind": [c.Options("sign", "uniform")],
        "random_state": c.RANDOM_STATE,
        "n_starts": [c.Interval("int", 1, None, whole_floats=True)],
        "initial_guess": [None, c.InstanceOf((Mapping,), "a mapping {name: value}")],
        "bounds": [
            None,
            c.Options("metadata"),
            c.InstanceOf((dict,), "a dict {name: (lo, hi)}"),
        ],
        "method": [None, c.Options(*_METHODS)],
        "estimate_x0": [c.Boolean()],
        "jacobian": [c.Options(*SOLVERS)],
        "diff_step": [None, _POSITIVE],
        "sensitivity_error_control": [c.Boolean()],
        "rtol": [_POSITIVE],
        "atol": [c.Interval("real", 0, None)],
        # which of these scipy accepts depends on the method (_check_hyperparameters)
        "ftol": [None, c.Interval("real", 0, None)],
        "xtol": [None, c.Interval("real", 0, None)],
        "gtol": [None, c.Interval("real", 0, None)],
        "max_nfev": [None, c.Interval("int", 1, None)],
        "initial_step": [_POSITIVE],
        "rhs_difference": [c.Options(*SCHEMES)],
        "rel_step": [None, _POSITIVE],
        "mismatch_param": [None, _NAME],
        "mismatch_factor": [_POSITIVE],
        "mechanism": [None, c.InstanceOf((str,), "a mechanism name")],
        "max_rhs_evals_per_sample": [None, c.Interval("int", 1, None)],
        "max_seconds": [None, _POSITIVE],
    }

    def __init__(
        self,
        plant: Any = None,
        *,
        params: Any = None,
        perturbation: float = 0.3,
        perturbation_kind: str = "sign",
        random_state: Any = None,
        n_starts: int = 1,
        initial_guess: dict[str, float] | None = None,
        bounds: Any = None,
        method: str | None = None,
        estimate_x0: bool = False,
        jacobian: str = "sensitivity",
        diff_step: float | None = None,
        sensitivity_error_control: bool = False,
        rtol: float = 1e-8,
        atol: float = 1e-10,
        ftol: float = 1e-8,
        xtol: float = 1e-8,
        gtol: float = 1e-8,
        max_nfev: int | None = 100,
        initial_step: float = 0.3,
        rhs_difference: str = "analytic",
        rel_step: float | None = None,
        mismatch_param: str | None = None,
        mismatch_factor: float = 1.0,
        mechanism: str | None = None,
        max_rhs_evals_per_sample: int | None = RHS_EVALS_PER_SAMPLE,
        max_seconds: float | None = None,
    ) -> None:
        self.plant = plant
        self.params = params
        self.perturbation = perturbation
        self.perturbation_kind = perturbation_kind
        self.random_state = random_state
        self.n_starts = n_starts
        self.initial_guess = initial_guess
        self.bounds = bounds
        self.method = method
        self.estimate_x0 = estimate_x0
        self.jacobian = jacobian
        self.diff_step = diff_step
        self.sensitivity_error_control = sensitivity_error_control
        self.rtol = rtol
        self.atol = atol
        self.ftol = ftol
        self.xtol = xtol
        self.gtol = gtol
        self.max_nfev = max_nfev
        self.initial_step = initial_step
        self.rhs_difference = rhs_difference
        self.rel_step = rel_step
        self.mismatch_param = mismatch_param
        self.mismatch_factor = mismatch_factor
        self.mechanism = mechanism
        self.max_rhs_evals_per_sample = max_rhs_evals_per_sample
        self.max_seconds = max_seconds

    # ------------------------------------------------------------------ fitting

    def _fit(self, trajectory: Trajectory, mask: NDArray) -> None:
        t_start = time.perf_counter()
        plant = self.model_plant()
        names = parameter_names(plant, self.params)
        _check_record(trajectory, plant)
        n_free = len(names) + (plant.n_states if self.estimate_x0 else 0)
        self._check_enough(int(mask.sum()) * plant.n_outputs, n_free)
        lower, upper, bounded = parameter_bounds(plant, names, self.bounds)
        method = self._solver()

        # the free run needs the record only up to the last training sample
        end = int(np.flatnonzero(mask)[-1]) + 1
        t, u = trajectory.t[:end], trajectory.u[:end]
        y_train = trajectory.y[:end][mask[:end]]
        sd = np.std(y_train, axis=0)
        y_scale = np.where(
            sd > 0, sd, np.maximum(np.abs(np.mean(y_train, axis=0)), 1.0)
        )
        x0_data = (
            np.asarray(trajectory.x[0], dtype=float)
            if trajectory.x is not None
            else np.asarray(plant.x0, dtype=float)
        )
        ctx = _FitContext(
            self, names, t, u, mask[:end], trajectory.y[:end], y_scale, plant=plant
        )
        starts = start_values(
            plant,
            names,
            lower,
            upper,
            initial_guess=self.initial_guess,
            n_starts=self.n_starts,
            perturbation=self.perturbation,
            perturbation_kind=self.perturbation_kind,
            random_state=self.random_state,
        )
        best = run_starts(
            ctx,
            starts,
            lower,
            upper,
            x0=x0_data,
            x0_scale=plant.scale if self.estimate_x0 else None,
            method=method,
            bounded=bounded,
        )
        res, tr, rows = best.result, best.transform, best.rows
        theta = tr.theta(res.x)
        self.params_ = {n: float(v) for n, v in zip(names, theta, strict=True)}
        self.plant_ = plant.replace(**self.params_)
        x0_est = tr.x0(res.x)
        self.x0_ = x0_est if x0_est is not None else np.asarray(plant.x0, dtype=float)
        self.initial_params_ = rows[best.best_start]["initial"]
        self.names_ = names
        self.method_used_ = method
        self.cost_ = best.cost
        self.result_ = res
        self.starts_ = rows
        self.best_start_ = best.best_start
        self.n_distinct_minima_ = best.n_minima
        self.multistart_note_ = minima_note(rows, best.best_start)
        self.nfev_ = sum(r["nfev"] for r in rows)
        self.njev_ = sum(r["njev"] for r in rows)
        self.n_ode_solves_ = ctx.n_solves
        self.n_count_stops_ = ctx.stops.count
        self.n_clock_stops_ = ctx.stops.clock
        self.n_residuals_ = int(res.fun.size)
        unc = uncertainty(res, tr)
        self.std_errors_ = {n: float(unc.std_errors[j]) for j, n in enumerate(names)}
        self.x0_std_errors_ = unc.x0_std_errors
        self.covariance_q_ = unc.covariance_q
        self.correlation_ = unc.correlation
        self.n_warmup_ = 1
        self.fit_seconds_ = time.perf_counter() - t_start

    def model_plant(self) -> Any:
        """The model fitted: ``plant``, or under a model mismatch (``mismatch_param``,
        ``mechanism``) the mismatched model built from it (:mod:`nlsysid.mismatch`)."""
        if self.mismatch_param is None and self.mechanism is None:
            return self.plant
        return mismatched_plant(
            self.plant,
            param=self.mismatch_param,
            factor=self.mismatch_factor,
            mechanism=self.mechanism,
        )

    # ------------------------------------------------------------------ validation

    def _solver(self) -> str:
        """scipy's method: the one given, else ``lm`` unbounded and ``trf`` bounded."""
        return self.method or ("lm" if self.bounds is None else "trf")

    def _check_hyperparameters(self) -> None:
        # scipy's termination tolerances (each None or >= 0, as declared): with lm each
        # at least machine epsilon, with trf/dogbox at least one of them
        eps = np.finfo(float).eps
        resolved = self._solver()
        if resolved == "lm" and self.bounds is not None:
            raise IdentificationError(
                "nl2sq: method 'lm' does not support bounds; use 'trf' or bounds=None"
            )
        tols = {k: getattr(self, k) for k in ("ftol", "xtol", "gtol")}
        if resolved == "lm":
            for key, v in tols.items():
                if v is None or v < eps:
                    raise IdentificationError(
                        f"nl2sq: {key} must be a number >= machine epsilon with method "
                        f"{resolved!r}, got {v!r}"
                    )
        elif not any(v is not None and v >= eps for v in tols.values()):
            raise IdentificationError(
                f"nl2sq: at least one of ftol, xtol, gtol must be >= machine epsilon, "
                f"got {tols}"
            )
        check_starts(self.n_starts, self.perturbation)
        # the parameter names, bounds and initial guess need only the plant (a plant
        # with no grey-box parameters at all is check_plant's to report)
        plant = self.plant
        if plant is not None and (self.params is not None or plant.greybox_params):
            names = parameter_names(plant, self.params)
            lower, upper, _ = parameter_bounds(plant, names, self.bounds)
            check_initial_guess(self.initial_guess, names, lower, upper)
            try:
                check_mismatch(
                    plant,
                    names,
                    param=self.mismatch_param,
                    factor=self.mismatch_factor,
                    mechanism=self.mechanism,
                )
            except MismatchError as err:
                raise IdentificationError(f"nl2sq: {err}") from None

    def check_plant(self, plant: Any) -> None:
        """NL2SQ estimates the plant's physical parameters: it needs ``greybox_params``
        (or an explicit ``params`` list)."""
        if self.params is None and not getattr(plant, "greybox_params", ()):
            raise IdentificationError(
                f"nl2sq estimates the plant's physical parameters, but plant "
                f"{getattr(plant, 'name', plant)} declares no greybox_params "
                "(give method.params, or choose another method)"
            )

    # ------------------------------------------------------------------ simulation

    def _simulate(self, trajectory: Trajectory) -> Trajectory:
        plant = self.plant_
        if trajectory.n_inputs != plant.n_inputs:
            raise IdentificationError(
                f"nl2sq: the trajectory has {trajectory.n_inputs} input(s); the model "
                f"has {plant.n_inputs}"
            )
        x0 = (
            np.asarray(trajectory.x[0], dtype=float)
            if trajectory.x is not None
            else np.asarray(self.x0_, dtype=float)
        )
        try:
            plant.check_state(x0)
        except ValueError as err:
            x, status, msg = None, "diverged", f"initial state outside the model: {err}"
        else:
            x, status, msg = free_run(plant, trajectory.t, trajectory.u, x0, self)
        if x is None:
            x = np.full((trajectory.n_samples, plant.n_states), np.nan)
        ok = status == "ok"
        return Trajectory(
            t=trajectory.t,
            u=trajectory.u,
            y=plant.output(x),
            x=x,
            name=self.name,
            allow_nonfinite=not ok,
            meta={
                "status": "ok" if ok else "diverged",
                "message": msg,
                "method": self.name,
                "n_warmup": self.n_warmup_,
            },
        )

    # ------------------------------------------------------------------ reports

    def extra_metrics(self) -> dict[str, float]:
        """Metrics for tracking: integrations stopped by the evaluation budget
        (``fit/count_stops``) and by the wall-clock valve (``fit/clock_stops``)."""
        self._check_fitted()
        return {
            "fit/count_stops": float(self.n_count_stops_),
            "fit/clock_stops": float(self.n_clock_stops_),
        }

    def run_tags(self) -> dict[str, str]:
        """Tags for tracking: a fit the wall clock cut is tagged ``clock_stop`` (its
        result depends on the machine's load), so a report can exclude or flag it."""
        self._check_fitted()
        return {"clock_stop": "true"} if self.n_clock_stops_ else {}

    def complexity(self) -> int:
        """Number of estimated parameters (initial states included when estimated)."""
        self._check_fitted()
        return len(self.names_) + (self.plant.n_states if self.estimate_x0 else 0)

    def summary(self) -> dict[str, Any]:
        """Fitted values with units, standard errors, reference (true) values, relative
        errors, the method that ran and the cost of the fit; for the multi-start each
        start's outcome (``"starts"``), how many minima they ended in and a plain
        statement of it (``"multistart"``)."""
        self._check_fitted()
        info = self.plant.param_info()
        ref = self.plant.params
        rows = {}
        for n in self.names_:
            v, r = self.params_[n], float(ref[n])
            rows[n] = {
                "value": v,
                "std_error": self.std_errors_[n],
                "unit": info[n]["unit"],
                "true": r,
                "rel_error": abs(v - r) / abs(r) if r != 0 else abs(v - r),
                "initial": self.initial_params_[n],
            }
        corr = np.where(np.isfinite(self.correlation_), self.correlation_, np.nan)
        out: dict[str, Any] = {
            "method": self.name,
            "plant": self.plant.name,
            "optimizer": "scipy.optimize.least_squares",
            "method_used": self.method_used_,
            "jacobian": self.jacobian,
            "parameters": rows,
            "true_values_note": (
                "'true' is the value in the plant given (the truth for data simulated "
                "from it)"
            ),
            "correlation": [
                [None if np.isnan(c) else float(c) for c in row] for row in corr
            ],
            "cost": self.cost_,
            "n_residuals": self.n_residuals_,
            "n_parameters": self.complexity(),
            "n_ode_solves": self.n_ode_solves_,
            "nfev": self.nfev_,
            "njev": self.njev_,
            "n_starts": int(self.n_starts),
            "best_start": self.best_start_,
            "n_distinct_minima": self.n_distinct_minima_,
            "multistart": self.multistart_note_,
            "starts": [_start_outcome(r) for r in self.starts_],
            "status": int(self.result_.status),
            "message": str(self.result_.message),
            "n_warmup": self.n_warmup_,
            "fit_seconds": self.fit_seconds_,
            "model_mismatch": {
                "mismatch_param": self.mismatch_param,
                "mismatch_factor": self.mismatch_factor,
                "mechanism": self.mechanism,
            },
            "count_stops": self.n_count_stops_,
            "clock_stops": self.n_clock_stops_,
        }
        if self.estimate_x0:
            out["x0"] = {
                s: {"value": float(v), "std_error": float(e)}
                for s, v, e in zip(
                    self.plant.state_names, self.x0_, self.x0_std_errors_, strict=True
                )
            }
        return out


def _start_outcome(row: dict[str, Any]) -> dict[str, Any]:
    """One start's outcome for ``summary()``: where it began and ended, at what cost."""
    keys = ("start", "initial", "final", "cost", "cost_ratio", "distance", "minimum")
    return {k: row[k] for k in keys} | {"converged": row["converged"]}


def _check_record(trajectory: Trajectory, plant: Any) -> None:
    """The record's inputs, outputs (and states, if any) are the plant's."""
    if trajectory.n_inputs != plant.n_inputs or trajectory.n_outputs != plant.n_outputs:
        raise IdentificationError(
            f"nl2sq: the trajectory has {trajectory.n_inputs} input(s) and "
            f"{trajectory.n_outputs} output(s); plant {plant.name!r} has "
            f"{plant.n_inputs} and {plant.n_outputs}"
        )
    if trajectory.x is not None and trajectory.n_states != plant.n_states:
        raise IdentificationError(
            f"nl2sq: the trajectory has {trajectory.n_states} states; plant "
            f"{plant.name!r} has {plant.n_states}"
        )
