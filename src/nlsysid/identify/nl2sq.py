"""NL2SQ: grey-box output-error fit of a plant's physical parameters (paper §3.2).

The model is the plant itself with its uncertain parameters ``theta`` (``plant.greybox_params``:
three-tank ``c12, c23, c3``; CSTR ``hA, k0, E_over_R``; heat exchanger ``UA``; bioreactor
``mu_max, Km, K1``; column ``alpha``) left free. For a trial ``theta`` the plant
``plant.replace(**theta)`` is simulated freely under the training input from the record's
initial state, and the residuals (paper Eqs. 20-21) are the simulated minus the measured
outputs at the training samples. Levenberg–Marquardt (Eqs. 25-26, scipy's MINPACK ``lm``)
minimises their sum of squares (Eqs. 18-19) with the Jacobian (Eq. 23) from forward
sensitivities (:mod:`nlsysid.identify.sensitivity`): one stacked integration of the state and
``dx/dtheta`` gives the residuals *and* the Jacobian, where a finite-difference Jacobian needs
one extra integration per parameter.
"""

from __future__ import annotations

import math
import time
import warnings
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from nlsysid.data import Trajectory
from nlsysid.identify.base import IdentificationError, Identifier, is_finite_real
from nlsysid.identify.sensitivity import SCHEMES, integrate_sensitivities
from nlsysid.simulate import integrate_zoh

#: value given to every residual of a trial parameter set whose simulation failed or blew
#: up (scaled units: a good fit has residuals of order 1e-3, a 30 % error of order 1-10)
PENALTY = 1e3

_JACOBIANS = ("sensitivity", "2-point", "3-point")
_PERTURBATIONS = ("sign", "uniform")


class _Transform:
    """Map between the free vector ``q`` the optimiser sees and ``(theta, x0)``.

    Physical parameter ``j`` with a finite lower bound ``lo`` is ``theta = lo + (r - lo)
    exp(q)`` (``r`` the start value): the scale of every parameter is its own, so
    ``k0 = 7.2e10`` and ``E/R = 9980`` enter with columns of comparable size, and the
    admissible lower bound can never be crossed. Without a lower bound ``theta = r + |r|
    q``. Initial states are ``x0 = x0_ref + scale * q``. Upper bounds become bounds on
    ``q`` (for ``trf``).
    """

    def __init__(
        self,
        ref: NDArray,
        lower: NDArray,
        upper: NDArray,
        x0_ref: NDArray | None,
        x0_scale: NDArray | None,
    ) -> None:
        self.ref = ref
        self.lower = lower
        self.upper = upper
        self.log = np.isfinite(lower)
        self.lin_scale = np.where(np.abs(ref) > 0, np.abs(ref), 1.0)
        self.x0_ref = x0_ref
        self.x0_scale = x0_scale
        self.p = ref.size

    def theta(self, q: NDArray) -> NDArray:
        qp = q[: self.p]
        # both branches are evaluated; the unused one may overflow or be -inf + inf
        with np.errstate(all="ignore"):
            return np.where(
                self.log,
                self.lower
                + (self.ref - self.lower) * np.exp(np.where(self.log, qp, 0.0)),
                self.ref + self.lin_scale * qp,
            )

    def dtheta_dq(self, q: NDArray) -> NDArray:
        th = self.theta(q)
        with np.errstate(all="ignore"):
            return np.where(self.log, th - self.lower, self.lin_scale)

    def x0(self, q: NDArray) -> NDArray | None:
        if self.x0_ref is None:
            return None
        return self.x0_ref + self.x0_scale * q[self.p :]

    def q_bounds(self) -> tuple[NDArray, NDArray]:
        with np.errstate(divide="ignore", invalid="ignore"):
            hi_log = np.log((self.upper - self.lower) / (self.ref - self.lower))
        hi = np.where(self.log, hi_log, (self.upper - self.ref) / self.lin_scale)
        lo = np.where(self.log, -np.inf, (self.lower - self.ref) / self.lin_scale)
        k = 0 if self.x0_ref is None else self.x0_ref.size
        return (
            np.concatenate([lo, np.full(k, -np.inf)]),
            np.concatenate([hi, np.full(k, np.inf)]),
        )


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
    perturbation_kind : {"sign", "uniform"}
        Distribution of ``s`` (see ``perturbation``).
    random_state : int, Generator or None
        Seed of the start perturbations (``numpy.random.default_rng``).
    n_starts : int
        Multi-start: fits from this many seeded starts and keeps the lowest cost (ties:
        the earliest start).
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
        CVODES: the state's step sequence carries them; measured relative accuracy 1e-7
        to 1e-4 on the five plants, against 1e-8 with the test).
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
        alone changes the rate 900-fold); from the 8 sign patterns of a ±30 % start,
        MINPACK's own scaling converged in 6, a radius of 1.0 in 7, 0.3 in all 8.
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
    max_seconds : float
        Wall-clock budget of one integration (a stiff trial parameter set stops and
        counts as a blow-up).

    Attributes
    ----------
    plant_ : Plant
        The plant with the fitted parameters.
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
        One row per start (initial values, cost, evaluations, status).
    result_ : OptimizeResult
        scipy's result of the best start.
    fit_seconds_ : float
        Wall time of the fit.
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
        max_seconds: float = 20.0,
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
        self.max_seconds = max_seconds

    # ------------------------------------------------------------------ validation

    def _names(self) -> tuple[str, ...]:
        plant = self.plant
        if plant is None:
            raise IdentificationError(
                "nl2sq is a grey-box method: it needs the plant (model structure); "
                "got plant=None"
            )
        info = plant.param_info()
        if self.params is None:
            names = tuple(plant.greybox_params)
            if not names:
                raise IdentificationError(
                    f"nl2sq: plant {plant.name!r} declares no grey-box parameters "
                    "(greybox_params is empty); pass params=[...]"
                )
        else:
            names = (
                (self.params,) if isinstance(self.params, str) else tuple(self.params)
            )
            if not names:
                raise IdentificationError("nl2sq: params is empty")
        for n in names:
            if n not in info:
                raise IdentificationError(
                    f"nl2sq: params names {n!r}, not a parameter of plant {plant.name!r}; its "
                    f"parameters are {', '.join(info)}"
                )
        if len(set(names)) != len(names):
            raise IdentificationError(f"nl2sq: duplicate parameter names in {names}")
        return names

    def _bounds(self, names: tuple[str, ...]) -> tuple[NDArray, NDArray, bool]:
        info = self.plant.param_info()
        meta = [tuple(map(float, info[n]["bounds"])) for n in names]
        lo = np.array([b[0] for b in meta])
        hi = np.array([b[1] for b in meta])
        b = self.bounds
        if b is None:
            return lo, hi, False
        if isinstance(b, str):
            if b != "metadata":
                raise IdentificationError(
                    f"nl2sq: bounds must be None, 'metadata' or a dict, got {b!r}"
                )
            return lo, hi, True
        if not isinstance(b, dict):
            raise IdentificationError(
                f"nl2sq: bounds must be None, 'metadata' or a dict, got {type(b).__name__}"
            )
        for n, pair in b.items():
            if n not in names:
                raise IdentificationError(
                    f"nl2sq: bounds given for {n!r}, which is not estimated ({names})"
                )
            try:
                a, c = (float(v) for v in pair)
            except (TypeError, ValueError):
                raise IdentificationError(
                    f"nl2sq: bounds of {n!r} must be a pair [lo, hi], got {pair!r}"
                ) from None
            if not a < c:
                raise IdentificationError(f"nl2sq: bounds of {n!r} must have lo < hi")
            j = names.index(n)
            lo[j], hi[j] = max(lo[j], a), min(hi[j], c)
        return lo, hi, True

    def _check_hyperparameters(self) -> None:
        if self.jacobian not in _JACOBIANS:
            raise IdentificationError(
                f"nl2sq: jacobian must be one of {_JACOBIANS}, got {self.jacobian!r}"
            )
        if self.perturbation_kind not in _PERTURBATIONS:
            raise IdentificationError(
                f"nl2sq: perturbation_kind must be one of {_PERTURBATIONS}, got "
                f"{self.perturbation_kind!r}"
            )
        if not (math.isfinite(self.perturbation) and 0 <= self.perturbation < 1):
            raise IdentificationError(
                f"nl2sq: perturbation must be in [0, 1), got {self.perturbation}"
            )
        if self.rhs_difference not in SCHEMES:
            raise IdentificationError(
                f"nl2sq: rhs_difference must be one of {', '.join(SCHEMES)}, got "
                f"{self.rhs_difference!r}"
            )
        if not (math.isfinite(self.initial_step) and self.initial_step > 0):
            raise IdentificationError(
                f"nl2sq: initial_step must be positive, got {self.initial_step}"
            )
        if int(self.n_starts) != self.n_starts or self.n_starts < 1:
            raise IdentificationError(
                f"nl2sq: n_starts must be a positive integer, got {self.n_starts}"
            )
        if self.method not in (None, "lm", "trf", "dogbox"):
            raise IdentificationError(
                f"nl2sq: method must be null, 'lm', 'trf' or 'dogbox', got {self.method!r}"
            )
        # scipy's termination tolerances: with lm each above machine epsilon; with
        # trf/dogbox each None or >= 0, at least one of them >= eps
        eps = np.finfo(float).eps
        resolved = self.method or ("lm" if self.bounds is None else "trf")
        tols = {k: getattr(self, k) for k in ("ftol", "xtol", "gtol")}
        for key, v in tols.items():
            if resolved == "lm":
                ok = v is not None and is_finite_real(v) and v >= eps
            else:
                ok = v is None or (is_finite_real(v) and v >= 0)
            if not ok:
                need = (
                    "a number >= machine epsilon"
                    if resolved == "lm"
                    else "null or >= 0"
                )
                raise IdentificationError(
                    f"nl2sq: {key} must be {need} with method {resolved!r}, got {v!r}"
                )
        if resolved != "lm" and not any(
            v is not None and v >= eps for v in tols.values()
        ):
            raise IdentificationError(
                f"nl2sq: at least one of ftol, xtol, gtol must be >= machine epsilon, "
                f"got {tols}"
            )
        mn = self.max_nfev
        if mn is not None and (
            isinstance(mn, bool) or not isinstance(mn, int | np.integer) or mn < 1
        ):
            raise IdentificationError(
                f"nl2sq: max_nfev must be a positive integer or null, got {mn!r}"
            )
        for key, strict in (("rtol", True), ("atol", False)):
            v = getattr(self, key)
            if not (is_finite_real(v) and (v > 0 if strict else v >= 0)):
                raise IdentificationError(
                    f"nl2sq: {key} must be a finite number {'>' if strict else '>='} 0, "
                    f"got {v!r}"
                )
        for key in ("diff_step", "rel_step", "max_seconds"):
            v = getattr(self, key)
            if v is not None and not (is_finite_real(v) and v > 0):
                raise IdentificationError(
                    f"nl2sq: {key} must be positive or null, got {v!r}"
                )
        # the parameter names, bounds and initial guess need only the plant (a plant
        # with no grey-box parameters at all is check_plant's to report)
        plant = self.plant
        if plant is not None and (self.params is not None or plant.greybox_params):
            names = self._names()
            self._bounds(names)
            for n in self.initial_guess or {}:
                if n not in names:
                    raise IdentificationError(
                        f"nl2sq: initial_guess names {n!r}, which is not estimated "
                        f"({names})"
                    )

    # ------------------------------------------------------------------ fitting

    def _fit(self, trajectory: Trajectory, mask: NDArray) -> None:
        t_start = time.perf_counter()
        names = self._names()
        plant = self.plant
        if (
            trajectory.n_inputs != plant.n_inputs
            or trajectory.n_outputs != plant.n_outputs
        ):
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
        n_free = len(names) + (plant.n_states if self.estimate_x0 else 0)
        self._check_enough(int(mask.sum()) * plant.n_outputs, n_free)
        lower, upper, bounded = self._bounds(names)
        method = self.method or ("trf" if bounded else "lm")
        if method == "lm" and bounded:
            raise IdentificationError(
                "nl2sq: method 'lm' does not support bounds; use 'trf' or bounds=None"
            )
        if method not in ("lm", "trf", "dogbox"):
            raise IdentificationError(f"nl2sq: unknown least_squares method {method!r}")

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
        ctx = _FitContext(self, names, t, u, mask[:end], trajectory.y[:end], y_scale)

        starts = self._starts(names, lower, upper)
        rows: list[dict[str, Any]] = []
        best: tuple[float, int, Any, _Transform] | None = None
        for k, theta0 in enumerate(starts):
            tr = _Transform(
                theta0,
                lower,
                upper,
                x0_data.copy() if self.estimate_x0 else None,
                plant.scale.copy() if self.estimate_x0 else None,
            )
            ctx.transform, ctx.x0_fixed = tr, x0_data
            res, nfev, njev = ctx.solve(method, bounded)
            theta = tr.theta(res.x)
            rows.append(
                {
                    "start": k,
                    "initial": dict(zip(names, map(float, theta0), strict=True)),
                    "final": dict(zip(names, map(float, theta), strict=True)),
                    "cost": float(res.cost),
                    "nfev": nfev,
                    "njev": njev,
                    "status": int(res.status),
                    "message": str(res.message),
                }
            )
            if best is None or res.cost < best[0]:
                best = (float(res.cost), k, res, tr)
        if best is None:  # unreachable: n_starts >= 1 is checked
            raise IdentificationError("nl2sq: no start was run")
        cost, k_best, res, tr = best
        theta = tr.theta(res.x)
        self.params_ = {n: float(v) for n, v in zip(names, theta, strict=True)}
        self.plant_ = plant.replace(**self.params_)
        x0_est = tr.x0(res.x)
        self.x0_ = x0_est if x0_est is not None else np.asarray(plant.x0, dtype=float)
        self.initial_params_ = rows[k_best]["initial"]
        self.names_ = names
        self.method_used_ = method
        self.cost_ = cost
        self.result_ = res
        self.starts_ = rows
        self.best_start_ = k_best
        self.nfev_ = sum(r["nfev"] for r in rows)
        self.njev_ = sum(r["njev"] for r in rows)
        self.n_ode_solves_ = ctx.n_solves
        self.n_residuals_ = int(res.fun.size)
        self._uncertainty(res, tr)
        self.n_warmup_ = 1
        self.fit_seconds_ = time.perf_counter() - t_start

    def _starts(
        self, names: tuple[str, ...], lower: NDArray, upper: NDArray
    ) -> list[NDArray]:
        """Seeded start values (one row per start)."""
        rng = np.random.default_rng(self.random_state)
        values = self.plant.params
        guess = dict(self.initial_guess or {})
        for n in guess:
            if n not in names:
                raise IdentificationError(
                    f"nl2sq: initial_guess names {n!r}, which is not estimated ({names})"
                )
        centre = np.array([float(guess.get(n, values[n])) for n in names])
        explicit = np.array([n in guess for n in names])
        for j, n in enumerate(names):
            if explicit[j] and not lower[j] < centre[j] < upper[j]:
                raise IdentificationError(
                    f"nl2sq: initial_guess {n} = {centre[j]:g} lies outside its range "
                    f"({lower[j]:g}, {upper[j]:g})"
                )
        # every draw is made up front, so start k does not depend on the fits before it
        shape = (int(self.n_starts), len(names))
        if self.perturbation_kind == "sign":
            s = rng.choice(np.array([-1.0, 1.0]), size=shape)
        else:
            s = rng.uniform(-1.0, 1.0, size=shape)
        out = []
        for k in range(shape[0]):
            th = centre * (1.0 + self.perturbation * s[k])
            if k == 0:
                th = np.where(explicit, centre, th)
            # a start outside the admissible range moves halfway back towards the centre
            th = np.where(th <= lower, 0.5 * (lower + centre), th)
            th = np.where(th >= upper, 0.5 * (upper + centre), th)
            out.append(th)
        return out

    def _uncertainty(self, res: Any, tr: _Transform) -> None:
        """Standard errors and correlations from the Jacobian at the solution."""
        jac = np.asarray(res.jac, dtype=float)
        m, nq = jac.shape
        dof = m - nq
        s2 = 2.0 * float(res.cost) / dof if dof > 0 else math.nan
        with np.errstate(all="ignore"):
            cov_q = (
                s2 * np.linalg.pinv(jac.T @ jac)
                if np.all(np.isfinite(jac))
                else (np.full((nq, nq), np.nan))
            )
            sd_q = np.sqrt(np.clip(np.diag(cov_q), 0.0, None))
            corr = cov_q / np.outer(sd_q, sd_q)
        p = tr.p
        g = np.abs(tr.dtheta_dq(res.x))
        self.std_errors_ = {n: float(g[j] * sd_q[j]) for j, n in enumerate(self.names_)}
        self.x0_std_errors_ = None if tr.x0_scale is None else tr.x0_scale * sd_q[p:]
        self.covariance_q_ = cov_q
        self.correlation_ = corr[:p, :p]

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
            x, status, msg = integrate_zoh(
                plant.rhs,
                trajectory.t,
                trajectory.u,
                x0,
                jac=plant.jacobian_x,
                rtol=self.rtol,
                atol=self.atol * plant.scale,
                bound=_blowup_bound(plant, x0),
                max_seconds=self.max_seconds,
            )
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

    def complexity(self) -> int:
        """Number of estimated parameters (initial states included when estimated)."""
        self._check_fitted()
        return len(self.names_) + (self.plant.n_states if self.estimate_x0 else 0)

    def check_plant(self, plant: Any) -> None:
        """NL2SQ estimates the plant's physical parameters: it needs ``greybox_params``
        (or an explicit ``params`` list)."""
        if self.params is None and not getattr(plant, "greybox_params", ()):
            raise IdentificationError(
                f"nl2sq estimates the plant's physical parameters, but plant "
                f"{getattr(plant, 'name', plant)} declares no greybox_params "
                "(give method.params, or choose another method)"
            )

    def summary(self) -> dict[str, Any]:
        """Fitted values with units, standard errors, reference (true) values, relative
        errors, the method that ran and the cost of the fit."""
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
            "status": int(self.result_.status),
            "message": str(self.result_.message),
            "n_warmup": self.n_warmup_,
            "fit_seconds": self.fit_seconds_,
        }
        if self.estimate_x0:
            out["x0"] = {
                s: {"value": float(v), "std_error": float(e)}
                for s, v, e in zip(
                    self.plant.state_names, self.x0_, self.x0_std_errors_, strict=True
                )
            }
        return out


def _blowup_bound(plant: Any, x0: NDArray) -> NDArray:
    """States beyond this are a blow-up (1e6 times the typical magnitude)."""
    return 1e6 * np.maximum(plant.scale, np.abs(x0))


class _FitContext:
    """Residuals and Jacobian of one NL2SQ problem; counts the integrations."""

    def __init__(
        self,
        est: NL2SQ,
        names: tuple[str, ...],
        t: NDArray,
        u: NDArray,
        mask: NDArray,
        y: NDArray,
        y_scale: NDArray,
    ) -> None:
        self.est = est
        self.names = names
        self.t, self.u, self.mask, self.y = t, u, mask, y
        self.y_scale = y_scale
        self.C = est.plant.output_matrix()
        self.n_solves = 0
        self.transform: _Transform
        self.x0_fixed: NDArray
        self._cache: tuple[NDArray, NDArray] | None = None

    # one trial parameter set -> (plant, x0) or None when inadmissible
    def _model(self, q: NDArray) -> tuple[Any, NDArray] | None:
        from nlsysid.plants.base import PlantConfigError

        theta = self.transform.theta(q)
        if not np.all(np.isfinite(theta)):
            return None
        try:
            plant = self.est.plant.replace(
                **{n: float(v) for n, v in zip(self.names, theta, strict=True)}
            )
        except PlantConfigError:
            return None
        x0 = self.transform.x0(q)
        x0 = self.x0_fixed if x0 is None else x0
        try:
            plant.check_state(x0)
        except ValueError:
            return None
        return plant, x0

    def _residual(self, x: NDArray) -> NDArray:
        y = x @ self.C.T
        r = ((y - self.y) / self.y_scale)[self.mask].ravel()
        return np.where(np.isfinite(r), r, PENALTY)

    def _atol(self, plant: Any) -> NDArray:
        return self.est.atol * plant.scale

    def fun_plain(self, q: NDArray) -> NDArray:
        m = self._model(q)
        if m is None:
            return np.full(int(self.mask.sum()) * self.C.shape[0], PENALTY)
        plant, x0 = m
        self.n_solves += 1
        x, _, _ = integrate_zoh(
            plant.rhs,
            self.t,
            self.u,
            x0,
            jac=plant.jacobian_x,
            rtol=self.est.rtol,
            atol=self._atol(plant),
            bound=_blowup_bound(plant, x0),
            max_seconds=self.est.max_seconds,
        )
        return self._residual(x)

    def _sens(self, q: NDArray) -> tuple[NDArray, NDArray]:
        nq = q.size
        n_res = int(self.mask.sum()) * self.C.shape[0]
        m = self._model(q)
        if m is None:
            return np.full(n_res, PENALTY), np.zeros((n_res, nq))
        plant, x0 = m
        tr = self.transform
        self.n_solves += 1
        try:
            res = integrate_sensitivities(
                plant,
                self.names,
                self.t,
                self.u,
                x0,
                dtheta_dq=tr.dtheta_dq(q),
                s0=None if tr.x0_scale is None else np.diag(tr.x0_scale),
                scheme=self.est.rhs_difference,
                rel_step=self.est.rel_step,
                rtol=self.est.rtol,
                atol=self._atol(plant),
                sens_atol=None if self.est.sensitivity_error_control else np.inf,
                bound=_blowup_bound(plant, x0),
                max_seconds=self.est.max_seconds,
            )
        except ValueError:  # no admissible difference step at this trial point
            return np.full(n_res, PENALTY), np.zeros((n_res, nq))
        r = self._residual(res.x)
        dy = np.einsum("ij,njq->niq", self.C, res.S) / self.y_scale[None, :, None]
        jac = dy[self.mask].reshape(n_res, nq)
        jac = np.where(np.isfinite(jac), jac, 0.0)
        return r, jac

    def fun_sens(self, q: NDArray) -> NDArray:
        r, jac = self._sens(q)
        self._cache = (q.copy(), jac)
        return r

    def jac_sens(self, q: NDArray) -> NDArray:
        if self._cache is not None and np.array_equal(self._cache[0], q):
            return self._cache[1]
        _, jac = self._sens(q)
        self._cache = (q.copy(), jac)
        return jac

    def solve(self, method: str, bounded: bool) -> tuple[Any, int, int]:
        est = self.est
        tr = self.transform
        nq = tr.p + (0 if tr.x0_ref is None else tr.x0_ref.size)
        q0 = np.zeros(nq)
        self._cache = None
        kw: dict[str, Any] = {
            "method": method,
            "ftol": est.ftol,
            "xtol": est.xtol,
            "gtol": est.gtol,
            "max_nfev": est.max_nfev,
            # an isotropic trust region in q (log units) whose first radius is
            # ``initial_step``: MINPACK starts at 100 ||diag q0|| (or 100 when q0 = 0) and
            # trf at ||q0 / x_scale|| (or 1), so each gets the x_scale that makes it so
            "x_scale": est.initial_step / (100.0 if method == "lm" else 1.0),
        }
        if bounded or method != "lm":
            lo, hi = tr.q_bounds()
            kw["bounds"] = (lo, hi)
        with warnings.catch_warnings():
            # trial parameter sets far from the optimum may be stiff or blow up; the
            # solver's complaints about them are handled (PENALTY), not news
            warnings.simplefilter("ignore", UserWarning)
            if est.jacobian == "sensitivity":
                res = least_squares(self.fun_sens, q0, jac=self.jac_sens, **kw)
            else:
                res = least_squares(
                    self.fun_plain, q0, jac=est.jacobian, diff_step=est.diff_step, **kw
                )
        njev = int(res.njev) if res.njev is not None else 0
        return res, int(res.nfev), njev
