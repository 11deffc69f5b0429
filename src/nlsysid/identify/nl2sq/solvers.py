"""NL2SQ's solvers: one start's ``scipy.optimize.least_squares`` run, one function per
Jacobian (the estimator's ``jacobian=`` picks it from :data:`SOLVERS`).

Levenberg–Marquardt (paper Eqs. 25-26, MINPACK's ``lm``) minimises the sum of squared
residuals (Eqs. 18-19); ``trf``/``dogbox`` when there are bounds.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import OptimizeResult, least_squares

from nlsysid.identify.nl2sq.residuals import _FitContext


def solve_sensitivity(
    ctx: _FitContext, q0: NDArray, options: dict[str, Any]
) -> OptimizeResult:
    """Forward-sensitivity Jacobian: residuals and Jacobian from one stacked
    integration (``jac_sens`` reuses what ``fun_sens`` computed at the same point)."""
    return least_squares(ctx.fun_sens, q0, jac=ctx.jac_sens, **options)


def solve_difference(
    ctx: _FitContext, q0: NDArray, options: dict[str, Any], scheme: str
) -> OptimizeResult:
    """scipy's difference Jacobian of the residual (``scheme`` "2-point" or "3-point":
    one or two extra integrations per free parameter)."""
    return least_squares(
        ctx.fun_plain, q0, jac=scheme, diff_step=ctx.est.diff_step, **options
    )


#: ``jacobian=`` -> the solver that runs one start
SOLVERS: dict[str, Callable[..., OptimizeResult]] = {
    "sensitivity": solve_sensitivity,
    "2-point": partial(solve_difference, scheme="2-point"),
    "3-point": partial(solve_difference, scheme="3-point"),
}


def least_squares_options(
    est: Any,
    method: str,
    bounded: bool,
    q_bounds: Callable[[], tuple[NDArray, NDArray]],
) -> dict[str, Any]:
    """Keywords of ``least_squares`` shared by every solver (``q_bounds`` is called
    only when bounds are passed)."""
    options: dict[str, Any] = {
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
        options["bounds"] = q_bounds()
    return options


def solve(
    ctx: _FitContext, method: str, bounded: bool
) -> tuple[OptimizeResult, int, int]:
    """Run the start ``ctx`` is set to from ``q = 0`` (its start values);
    ``(result, nfev, njev)``."""
    est = ctx.est
    tr = ctx.transform
    q0 = np.zeros(tr.n_free)
    options = least_squares_options(est, method, bounded, tr.q_bounds)
    with warnings.catch_warnings():
        # trial parameter sets far from the optimum may be stiff or blow up; the
        # solver's complaints about them are handled (PENALTY), not news
        warnings.simplefilter("ignore", UserWarning)
        res = SOLVERS[est.jacobian](ctx, q0, options)
    njev = int(res.njev) if res.njev is not None else 0
    return res, int(res.nfev), njev
